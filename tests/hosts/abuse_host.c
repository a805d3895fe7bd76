/* abuse_host.c: a careless FMI 2.0 host in C, for running a native FMU under valgrind.
 *
 *   abuse_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID REAL_INPUT_VRS N_STEPS
 *
 * REAL_INPUT_VRS is a comma-separated list of the value references of the FMU's Real inputs.
 * Makes every bad call the FMU must refuse (bad fmi2Instantiate arguments, NULL arrays, unknown
 * value references, strings, steps at the wrong time or of a bad size, NaN inputs, FMU states of
 * the wrong size or made of garbage, NULL status pointers, unsupported functions), checking
 * each status against what the FMU must return, then runs N_STEPS good irregular steps with
 * changing inputs, copies and restores FMU states along the way and frees everything.
 * Prints one line per mismatch and "ok N" at the end; exit status 0 when every status was the
 * expected one.
 */

#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static int n_checks, n_wrong, n_messages;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    char text[4096];
    va_list ap;
    (void)env; (void)instance; (void)status; (void)category;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);   /* the FMU passes finished text, '%' doubled */
    va_end(ap);
    n_messages++;
}

static void expect(const char *what, int got, int want) {
    n_checks++;
    if (got != want) {
        n_wrong++;
        printf("MISMATCH %s: status %d, expected %d\n", what, got, want);
    }
}

#define GET(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); \
    if (!name) { printf("missing %s\n", #name); return 2; }

int main(int argc, char **argv) {
    char path[4096];
    void *lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2ValueReference inputs[64], unknown = 99999;
    fmi2Real values[64], out = 0.0, t = 0.0, h, nan = NAN;
    fmi2String names[2] = {"logStatusError", "noSuchCategory"};
    size_t n_in = 0, size = 0;
    int k, n;
    char *tok;

    if (argc != 6) {
        fprintf(stderr, "usage: abuse_host DIR MODEL_IDENTIFIER GUID REAL_INPUT_VRS N_STEPS\n");
        return 2;
    }
    for (tok = strtok(argv[4], ","); tok && n_in < 64; tok = strtok(NULL, ","))
        inputs[n_in++] = (fmi2ValueReference)atoi(tok);
    n = atoi(argv[5]);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { printf("dlopen: %s\n", dlerror()); return 2; }
    {
        GET(fmi2Instantiate) GET(fmi2FreeInstance) GET(fmi2SetDebugLogging)
        GET(fmi2SetupExperiment) GET(fmi2EnterInitializationMode) GET(fmi2ExitInitializationMode)
        GET(fmi2Terminate) GET(fmi2Reset) GET(fmi2GetReal) GET(fmi2SetReal) GET(fmi2GetString)
        GET(fmi2SetString) GET(fmi2GetInteger) GET(fmi2DoStep) GET(fmi2CancelStep)
        GET(fmi2GetFMUstate) GET(fmi2SetFMUstate) GET(fmi2FreeFMUstate)
        GET(fmi2SerializedFMUstateSize) GET(fmi2SerializeFMUstate) GET(fmi2DeSerializeFMUstate)
        GET(fmi2GetStatus) GET(fmi2GetRealStatus) GET(fmi2GetBooleanStatus)
        GET(fmi2GetDirectionalDerivative) GET(fmi2SetRealInputDerivatives)
        fmi2Component c;
        fmi2FMUstate state = NULL, copy = NULL;
        fmi2Byte *bytes, garbage[64];
        fmi2Status st;
        fmi2Real last;
        fmi2Boolean terminated;
        fmi2String s_out = NULL;

        /* fmi2Instantiate */
        expect("instantiate NULL name", fmi2Instantiate(NULL, fmi2CoSimulation, argv[3], NULL, &cb,
                                                        fmi2False, fmi2True) != NULL, 0);
        expect("instantiate empty name", fmi2Instantiate("", fmi2CoSimulation, argv[3], NULL, &cb,
                                                         fmi2False, fmi2True) != NULL, 0);
        expect("instantiate model exchange", fmi2Instantiate("x", fmi2ModelExchange, argv[3], NULL,
                                                             &cb, fmi2False, fmi2True) != NULL, 0);
        expect("instantiate wrong guid", fmi2Instantiate("x", fmi2CoSimulation, "{0}", NULL, &cb,
                                                         fmi2False, fmi2True) != NULL, 0);
        expect("instantiate NULL callbacks", fmi2Instantiate("x", fmi2CoSimulation, argv[3], NULL,
                                                             NULL, fmi2False, fmi2True) != NULL, 0);
        c = fmi2Instantiate("abused %s %n", fmi2CoSimulation, argv[3], "file:///nowhere", &cb,
                            fmi2False, fmi2False);
        if (!c) { printf("fmi2Instantiate returned NULL\n"); return 2; }

        /* logging, values */
        expect("logging NULL categories", fmi2SetDebugLogging(c, fmi2True, 2, NULL), fmi2Error);
        expect("logging unknown category", fmi2SetDebugLogging(c, fmi2True, 2, names), fmi2Error);
        expect("logging known category", fmi2SetDebugLogging(c, fmi2True, 1, names), fmi2OK);
        expect("getReal NULL arrays", fmi2GetReal(c, NULL, 3, NULL), fmi2Error);
        expect("getReal nothing", fmi2GetReal(c, NULL, 0, NULL), fmi2OK);
        expect("getReal unknown vr", fmi2GetReal(c, &unknown, 1, &out), fmi2Error);
        expect("getString", fmi2GetString(c, inputs, 1, &s_out), fmi2Error);
        expect("setString", fmi2SetString(c, inputs, 1, &s_out), fmi2Error);
        expect("getInteger of a Real", fmi2GetInteger(c, inputs, 1, (fmi2Integer *)&out), fmi2Error);
        expect("doStep before init", fmi2DoStep(c, 0.0, 0.01, fmi2True), fmi2Error);
        expect("setup NaN start", fmi2SetupExperiment(c, fmi2False, 0.0, nan, fmi2False, 0.0),
               fmi2Error);
        expect("reset", fmi2Reset(c), fmi2OK);

        /* stepping */
        expect("setup", fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
        expect("enter init", fmi2EnterInitializationMode(c), fmi2OK);
        expect("exit init", fmi2ExitInitializationMode(c), fmi2OK);
        expect("doStep negative h", fmi2DoStep(c, 0.0, -0.01, fmi2True), fmi2Error);
        expect("doStep NaN t", fmi2DoStep(c, nan, 0.01, fmi2True), fmi2Error);
        expect("doStep", fmi2DoStep(c, 0.0, 0.01, fmi2True), fmi2OK);
        expect("doStep wrong t", fmi2DoStep(c, 5.0, 0.01, fmi2True), fmi2Error);
        for (k = 0; k < (int)n_in; k++) values[k] = nan;
        expect("setReal NaN inputs", fmi2SetReal(c, inputs, n_in, values), fmi2OK);
        expect("doStep NaN inputs", fmi2DoStep(c, 0.01, 0.01, fmi2True), fmi2Error);
        for (k = 0; k < (int)n_in; k++) values[k] = 1.0;
        expect("setReal inputs", fmi2SetReal(c, inputs, n_in, values), fmi2OK);
        expect("cancelStep", fmi2CancelStep(c), fmi2Error);

        /* FMU state */
        expect("getFMUstate NULL", fmi2GetFMUstate(c, NULL), fmi2Error);
        expect("getFMUstate", fmi2GetFMUstate(c, &state), fmi2OK);
        expect("getFMUstate again", fmi2GetFMUstate(c, &state), fmi2OK);
        expect("state size", fmi2SerializedFMUstateSize(c, state, &size), fmi2OK);
        bytes = (fmi2Byte *)malloc(size + 16);
        expect("serialize too small", fmi2SerializeFMUstate(c, state, bytes, size / 2), fmi2Error);
        expect("serialize", fmi2SerializeFMUstate(c, state, bytes, size + 16), fmi2OK);
        memset(garbage, 0x5a, sizeof garbage);
        expect("deserialize garbage", fmi2DeSerializeFMUstate(c, garbage, sizeof garbage, &copy),
               fmi2Error);
        expect("deserialize short", fmi2DeSerializeFMUstate(c, bytes, size - 1, &copy), fmi2Error);
        bytes[10] ^= 0x01;                                  /* inside the header: not ours */
        expect("deserialize altered", fmi2DeSerializeFMUstate(c, bytes, size, &copy), fmi2Error);
        bytes[10] ^= 0x01;
        expect("deserialize unaligned", fmi2DeSerializeFMUstate(c, bytes, size, &copy), fmi2OK);
        expect("setFMUstate NULL", fmi2SetFMUstate(c, NULL), fmi2Error);
        expect("setFMUstate garbage", fmi2SetFMUstate(c, (fmi2FMUstate)garbage), fmi2Error);
        expect("setFMUstate", fmi2SetFMUstate(c, copy), fmi2OK);
        expect("free copy", fmi2FreeFMUstate(c, &copy), fmi2OK);
        expect("free copy again", fmi2FreeFMUstate(c, &copy), fmi2OK);
        free(bytes);

        /* status, derivatives */
        expect("getStatus NULL", fmi2GetStatus(c, fmi2DoStepStatus, NULL), fmi2Error);
        expect("getRealStatus", fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &last), fmi2OK);
        expect("last successful time", last == 0.01, 1);
        expect("getBooleanStatus", fmi2GetBooleanStatus(c, fmi2Terminated, &terminated), fmi2OK);
        expect("directional derivative",
               fmi2GetDirectionalDerivative(c, NULL, 0, NULL, 0, NULL, NULL), fmi2Error);
        expect("input derivatives", fmi2SetRealInputDerivatives(c, NULL, 0, NULL, NULL), fmi2Error);

        /* a long good run, with a state restored half-way */
        t = 0.01;
        for (k = 0; k < n; k++) {
            int j;
            h = 0.001 + 0.004 * (k % 7);
            for (j = 0; j < (int)n_in; j++) values[j] = 3.0 * sin(0.01 * k + j);
            st = fmi2SetReal(c, inputs, n_in, values);
            if (st == fmi2OK) st = fmi2DoStep(c, t, h, fmi2True);
            if (st != fmi2OK) { expect("good step", st, fmi2OK); break; }
            t += h;
            if (k == n / 2) {
                expect("mid-run getFMUstate", fmi2GetFMUstate(c, &state), fmi2OK);
                expect("mid-run setFMUstate", fmi2SetFMUstate(c, state), fmi2OK);
            }
        }
        expect("free state", fmi2FreeFMUstate(c, &state), fmi2OK);
        expect("terminate", fmi2Terminate(c), fmi2OK);
        fmi2FreeInstance(c);
        fmi2FreeInstance(NULL);
    }
    dlclose(lib);
    printf("ok %d checks, %d wrong, %d messages\n", n_checks, n_wrong, n_messages);
    return n_wrong == 0 ? 0 : 1;
}
