/* c_host.c: a minimal FMI 2.0 co-simulation host in C, as a third-party tool would be.
 *
 *   c_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID VR_IN VR_OUT N_STEPS
 *
 * Loads binaries/linux64/<MODEL_IDENTIFIER>.so; twice instantiates it, initializes it, makes one
 * step and frees it, printing "cycle K ok" (the last free unloads pythonfmu's binary, the next
 * instantiate loads it again; Python, started by the FMU, stays); then instantiates it, sets
 * input VR_IN = 6.0 and steps N_STEPS irregular steps (h cycles 5, 10, 15, 20 ms), printing
 * "t value" of VR_OUT after each step; then makes a bad call (doStep at the wrong time) and
 * prints "bad-doStep STATUS", an unknown value reference ("bad-vr STATUS"), frees the instance
 * and prints "freed".
 * Log messages go to stderr. Exit status 0 unless the host itself failed to run the FMU.
 */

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

#define GET(T, name)                                                                         \
    T *name = (T *)dlsym(lib, #name);                                                        \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }

int main(int argc, char **argv) {
    char path[4096], resources[4200];
    void *lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    fmi2ValueReference vr_in, vr_out, bad = 99999;
    fmi2Real value = 6.0, out = 0.0, t = 0.0, h;
    int k, n;

    if (argc != 7) {
        fprintf(stderr, "usage: c_host DIR MODEL_IDENTIFIER GUID VR_IN VR_OUT N_STEPS\n");
        return 2;
    }
    vr_in = (fmi2ValueReference)atoi(argv[4]);
    vr_out = (fmi2ValueReference)atoi(argv[5]);
    n = atoi(argv[6]);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    snprintf(resources, sizeof resources, "file://%s/resources", argv[1]);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    {
        int cycle;
        GET(fmi2InstantiateTYPE, fmi2Instantiate)
        GET(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
        GET(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
        GET(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
        GET(fmi2SetRealTYPE, fmi2SetReal)
        GET(fmi2GetRealTYPE, fmi2GetReal)
        GET(fmi2DoStepTYPE, fmi2DoStep)
        GET(fmi2TerminateTYPE, fmi2Terminate)
        GET(fmi2FreeInstanceTYPE, fmi2FreeInstance)

        for (cycle = 0; cycle < 2; cycle++) {
            c = fmi2Instantiate("cycle", fmi2CoSimulation, argv[3], resources, &cb, fmi2False,
                                fmi2False);
            if (!c) { fprintf(stderr, "cycle %d: fmi2Instantiate returned NULL\n", cycle); return 2; }
            if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK &&
                fmi2EnterInitializationMode(c) == fmi2OK && fmi2ExitInitializationMode(c) == fmi2OK &&
                fmi2DoStep(c, 0.0, 0.01, fmi2True) == fmi2OK)
                printf("cycle %d ok\n", cycle);
            fmi2FreeInstance(c);
        }
        c = fmi2Instantiate("c_host", fmi2CoSimulation, argv[3], resources, &cb, fmi2False,
                            fmi2False);
        if (!c) { fprintf(stderr, "fmi2Instantiate returned NULL\n"); return 2; }
        if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
            fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK) {
            fprintf(stderr, "initialization failed\n");
            return 2;
        }
        for (k = 0; k < n; k++) {
            h = 0.005 * (1 + k % 4);
            if (fmi2SetReal(c, &vr_in, 1, &value) != fmi2OK || fmi2DoStep(c, t, h, fmi2True) != fmi2OK ||
                fmi2GetReal(c, &vr_out, 1, &out) != fmi2OK) {
                fprintf(stderr, "step %d failed\n", k);
                return 2;
            }
            t += h;
            printf("%.17g %.17g\n", t, out);
        }
        printf("bad-doStep %d\n", (int)fmi2DoStep(c, t + 1.0, 0.01, fmi2True));
        printf("bad-vr %d\n", (int)fmi2GetReal(c, &bad, 1, &out));
        fmi2Terminate(c);
        fmi2FreeInstance(c);
        printf("freed\n");
    }
    return 0;
}
