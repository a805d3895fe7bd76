/* c_step_loop.c: the same 6 FMI calls per step as bench/native_cost.py's ctypes loop, from C:
 * what the native FMUs themselves cost, with no Python around them.
 *
 *   c_step_loop CTRL_DIR CTRL_GUID MOTOR_DIR MOTOR_GUID TIMES_FILE VR_Y VR_R CTRL_OUT MOTOR_OUT
 *               U_INDEX W_INDEX VR_V REPEAT
 *
 * TIMES_FILE holds the communication points as raw doubles; CTRL_OUT and MOTOR_OUT are
 * comma-separated value references of the outputs read after each doStep (U_INDEX, W_INDEX:
 * where u and omega_meas are among them). Per step: controller setReal(y, r), doStep,
 * getReal(CTRL_OUT); motor setReal(V), doStep, getReal(MOTOR_OUT). Runs the whole sequence
 * REPEAT times (fresh instances each time) and prints the best ns per step.
 */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String i, fmi2Status s, fmi2String c,
                   fmi2String m, ...) {
    (void)e; (void)i; (void)c;
    if (s >= fmi2Error) fprintf(stderr, "%s\n", m);
}

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
} fmu;

static int load(fmu *f, const char *dir, const char *id) {
    char path[4096];
    void *lib;
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, id);
    if (!(lib = dlopen(path, RTLD_NOW | RTLD_LOCAL))) return fprintf(stderr, "%s\n", dlerror()), 1;
    *(void **)&f->instantiate = dlsym(lib, "fmi2Instantiate");
    *(void **)&f->free_instance = dlsym(lib, "fmi2FreeInstance");
    *(void **)&f->setup = dlsym(lib, "fmi2SetupExperiment");
    *(void **)&f->enter = dlsym(lib, "fmi2EnterInitializationMode");
    *(void **)&f->exit_init = dlsym(lib, "fmi2ExitInitializationMode");
    *(void **)&f->set_real = dlsym(lib, "fmi2SetReal");
    *(void **)&f->get_real = dlsym(lib, "fmi2GetReal");
    *(void **)&f->do_step = dlsym(lib, "fmi2DoStep");
    return !f->instantiate || !f->do_step;
}

static size_t vr_list(const char *text, fmi2ValueReference *out, size_t n) {
    size_t k = 0;
    char *copy = strdup(text), *tok;
    for (tok = strtok(copy, ","); tok && k < n; tok = strtok(NULL, ",")) out[k++] = atoi(tok);
    free(copy);
    return k;
}

static fmi2Component start(const fmu *f, const char *name, const char *guid,
                           const fmi2CallbackFunctions *cb, double t0) {
    fmi2Component c = f->instantiate(name, fmi2CoSimulation, guid, "", cb, fmi2False, fmi2False);
    if (c && f->setup(c, fmi2False, 0.0, t0, fmi2False, 0.0) == fmi2OK && f->enter(c) == fmi2OK
        && f->exit_init(c) == fmi2OK)
        return c;
    return NULL;
}

int main(int argc, char **argv) {
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmu ctrl, motor;
    fmi2ValueReference yr[2], c_out[64], m_out[64], v_vr;
    fmi2Real c_val[64], m_val[64], in[2], t, h, *times;
    size_t n_c, n_m, n_times, k;
    int u_i, w_i, repeat, r;
    double best = 1e300;
    FILE *fp;

    if (argc != 14) return fprintf(stderr, "usage: see the comment at the top\n"), 2;
    if (load(&ctrl, argv[1], "EMCController") || load(&motor, argv[3], "DCMotor")) return 2;
    yr[0] = atoi(argv[6]);
    yr[1] = atoi(argv[7]);
    n_c = vr_list(argv[8], c_out, 64);
    n_m = vr_list(argv[9], m_out, 64);
    u_i = atoi(argv[10]);
    w_i = atoi(argv[11]);
    v_vr = atoi(argv[12]);
    repeat = atoi(argv[13]);
    if (!(fp = fopen(argv[5], "rb"))) return 2;
    fseek(fp, 0, SEEK_END);
    n_times = (size_t)ftell(fp) / sizeof(double);
    rewind(fp);
    times = (double *)malloc(n_times * sizeof(double));
    if (fread(times, sizeof(double), n_times, fp) != n_times) return 2;
    fclose(fp);
    for (r = 0; r < repeat; r++) {
        struct timespec a, b;
        fmi2Component c = start(&ctrl, "ctrl", argv[2], &cb, times[0]);
        fmi2Component m = start(&motor, "motor", argv[4], &cb, times[0]);
        double y = 0.0, ns;
        if (!c || !m) return fprintf(stderr, "instantiation failed\n"), 2;
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (k = 0; k + 1 < n_times; k++) {
            t = times[k];
            h = times[k + 1] - t;
            in[0] = y;
            in[1] = t < 5.0 ? 6.0 : -4.0;
            if (ctrl.set_real(c, yr, 2, in) || ctrl.do_step(c, t, h, fmi2True)
                || ctrl.get_real(c, c_out, n_c, c_val) || motor.set_real(m, &v_vr, 1, &c_val[u_i])
                || motor.do_step(m, t, h, fmi2True) || motor.get_real(m, m_out, n_m, m_val))
                return fprintf(stderr, "step %lu failed\n", (unsigned long)k), 1;
            y = m_val[w_i];
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        ns = ((double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec))
             / (double)(n_times - 1);
        if (ns < best) best = ns;
        ctrl.free_instance(c);
        motor.free_instance(m);
    }
    printf("%.1f\n", best);
    free(times);
    return 0;
}
