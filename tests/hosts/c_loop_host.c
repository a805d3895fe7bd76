/* c_loop_host.c: a C co-simulation master closing the loop controller -> plant with two FMUs
 * (no Python of its own), as a third-party FMI tool would.
 *
 *   c_loop_host CTRL_DIR CTRL_ID CTRL_GUID PLANT_DIR PLANT_ID PLANT_GUID
 *               VR_U VR_Y VR_R VR_V VR_OMEGA_MEAS N_STEPS FREE_ORDER
 *
 * CTRL_DIR, PLANT_DIR: unzipped FMUs; *_ID: model identifiers (binaries/linux64/<ID>.so);
 * VR_U, VR_Y, VR_R: the controller's output u and inputs y, r; VR_V, VR_OMEGA_MEAS: the plant's
 * input V and output omega_meas. FREE_ORDER: "controller-first", "plant-first" or "none"
 * (round 1 only, then "1 exit with live instances" and exit without freeing anything).
 *
 * Two rounds. Round 1 instantiates the controller, then the plant; round 2 the plant, then the
 * controller (so a different FMU is the first to need Python). Each round initializes both,
 * reads the plant's omega_meas and makes N_STEPS (round 1) or N_STEPS / 4 + 1 (round 2) steps
 * of h = 5, 10, 15, 20 ms in turn:
 *     controller: y = omega_meas, r = 6.0, doStep(t, h), read u;
 *     plant:      V = u, doStep(t, h), read omega_meas;
 * printing "ROUND t u omega_meas" after each; then terminates both and frees them in
 * FREE_ORDER, printing "ROUND freed ID" after each fmi2FreeInstance returned; then
 * "ROUND python P" (P = Py_IsInitialized() of the libpython the FMUs loaded into the process,
 * -1 if none) and "ROUND mapped M" (M = how many files named *_pythonfmu.so are still mapped).
 * Prints "done" at the end. Log messages go to stderr. Exit status 0 unless the host failed to
 * run the FMUs.
 */

#define _GNU_SOURCE             /* RTLD_DEFAULT */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list ap;
    (void)env;
    fprintf(stderr, "[%d %s %s] ", (int)status, instance ? instance : "", category ? category : "");
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

typedef struct {
    const char *id, *guid;
    char resources[4200];
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2DoStepTYPE *doStep;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2Component c;
} Fmu;

static int load(Fmu *f, const char *dir, const char *id, const char *guid) {
    char path[4096];
    void *lib;
    f->id = id;
    f->guid = guid;
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, id);
    snprintf(f->resources, sizeof f->resources, "file://%s/resources", dir);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 0; }
#define GET(field, name)                                                                     \
    *(void **)&f->field = dlsym(lib, #name);                                                 \
    if (!f->field) { fprintf(stderr, "%s: missing %s\n", id, #name); return 0; }
    GET(instantiate, fmi2Instantiate)
    GET(setupExperiment, fmi2SetupExperiment)
    GET(enterInitializationMode, fmi2EnterInitializationMode)
    GET(exitInitializationMode, fmi2ExitInitializationMode)
    GET(setReal, fmi2SetReal)
    GET(getReal, fmi2GetReal)
    GET(doStep, fmi2DoStep)
    GET(terminate, fmi2Terminate)
    GET(freeInstance, fmi2FreeInstance)
#undef GET
    return 1;
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static int start(Fmu *f, int round) {
    char name[64];
    snprintf(name, sizeof name, "%s_%d", f->id, round);
    f->c = f->instantiate(name, fmi2CoSimulation, f->guid, f->resources, &callbacks, fmi2False,
                          fmi2False);
    if (!f->c) { fprintf(stderr, "round %d: %s: fmi2Instantiate returned NULL\n", round, f->id); return 0; }
    return 1;
}

static int initialize(Fmu *f, int round) {
    if (f->setupExperiment(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
        f->enterInitializationMode(f->c) != fmi2OK || f->exitInitializationMode(f->c) != fmi2OK) {
        fprintf(stderr, "round %d: %s: initialization failed\n", round, f->id);
        return 0;
    }
    return 1;
}

static void release(Fmu *f, int round) {
    f->terminate(f->c);
    f->freeInstance(f->c);
    f->c = NULL;
    printf("%d freed %s\n", round, f->id);
    fflush(stdout);     /* a crash in the next free must not lose what was done */
}

/* Py_IsInitialized() of the process's libpython (found as the FMUs found it), -1 if none. */
static int python_running(void) {
    int (*is_initialized)(void);
    *(void **)&is_initialized = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    return is_initialized ? is_initialized() : -1;
}

/* How many different files named *_pythonfmu.so are mapped into this process. */
static int mapped_pythonfmu_binaries(void) {
    char line[8192], seen[16][4096];
    int n = 0, i;
    FILE *maps = fopen("/proc/self/maps", "r");
    if (!maps) return -1;
    while (fgets(line, sizeof line, maps)) {
        char *path = strchr(line, '/');
        size_t len;
        if (!path) continue;
        len = strcspn(path, "\n");
        path[len] = '\0';
        if (len < 13 || strcmp(path + len - 13, "_pythonfmu.so") != 0) continue;
        for (i = 0; i < n && strcmp(seen[i], path) != 0; i++) {}
        if (i == n && n < 16) snprintf(seen[n++], sizeof seen[0], "%s", path);
    }
    fclose(maps);
    return n;
}

int main(int argc, char **argv) {
    Fmu ctrl, plant;
    fmi2ValueReference vr_u, vr_yr[2], vr_v, vr_meas;
    int n, k, round, plant_first_free;

    if (argc != 14 || (strcmp(argv[13], "controller-first") && strcmp(argv[13], "plant-first")
                       && strcmp(argv[13], "none"))) {
        fprintf(stderr, "usage: c_loop_host CTRL_DIR CTRL_ID CTRL_GUID PLANT_DIR PLANT_ID PLANT_GUID"
                        " VR_U VR_Y VR_R VR_V VR_OMEGA_MEAS N_STEPS"
                        " controller-first|plant-first|none\n");
        return 2;
    }
    memset(&ctrl, 0, sizeof ctrl);
    memset(&plant, 0, sizeof plant);
    if (!load(&ctrl, argv[1], argv[2], argv[3]) || !load(&plant, argv[4], argv[5], argv[6]))
        return 2;
    vr_u = (fmi2ValueReference)atoi(argv[7]);
    vr_yr[0] = (fmi2ValueReference)atoi(argv[8]);
    vr_yr[1] = (fmi2ValueReference)atoi(argv[9]);
    vr_v = (fmi2ValueReference)atoi(argv[10]);
    vr_meas = (fmi2ValueReference)atoi(argv[11]);
    n = atoi(argv[12]);
    plant_first_free = strcmp(argv[13], "plant-first") == 0;

    for (round = 1; round <= 2; round++) {
        fmi2Real t = 0.0, h, u = 0.0, meas = 0.0, yr[2];
        int steps = round == 1 ? n : n / 4 + 1;
        if (round == 1 ? !start(&ctrl, round) || !start(&plant, round)
                       : !start(&plant, round) || !start(&ctrl, round))
            return 2;
        if (!initialize(&ctrl, round) || !initialize(&plant, round)) return 2;
        if (plant.getReal(plant.c, &vr_meas, 1, &meas) != fmi2OK) {
            fprintf(stderr, "round %d: reading omega_meas failed\n", round);
            return 2;
        }
        for (k = 0; k < steps; k++) {
            h = 0.005 * (1 + k % 4);
            yr[0] = meas;
            yr[1] = 6.0;
            if (ctrl.setReal(ctrl.c, vr_yr, 2, yr) != fmi2OK ||
                ctrl.doStep(ctrl.c, t, h, fmi2True) != fmi2OK ||
                ctrl.getReal(ctrl.c, &vr_u, 1, &u) != fmi2OK ||
                plant.setReal(plant.c, &vr_v, 1, &u) != fmi2OK ||
                plant.doStep(plant.c, t, h, fmi2True) != fmi2OK ||
                plant.getReal(plant.c, &vr_meas, 1, &meas) != fmi2OK) {
                fprintf(stderr, "round %d: step %d failed\n", round, k);
                return 2;
            }
            t += h;
            printf("%d %.17g %.17g %.17g\n", round, t, u, meas);
        }
        fflush(stdout);
        if (strcmp(argv[13], "none") == 0) {
            printf("1 exit with live instances\n");
            return 0;
        }
        if (plant_first_free) {
            release(&plant, round);
            release(&ctrl, round);
        } else {
            release(&ctrl, round);
            release(&plant, round);
        }
        printf("%d python %d\n", round, python_running());
        printf("%d mapped %d\n", round, mapped_pythonfmu_binaries());
        fflush(stdout);
    }
    printf("done\n");
    return 0;
}
