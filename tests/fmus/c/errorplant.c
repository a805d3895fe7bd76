/* ErrorPlant: a first-order plant as an FMI 2.0 Co-Simulation FMU, for fault-injection tests of
 * the co-simulation master (see README.md next to this file).
 *
 *   d omega/dt = (V/k_v - omega)/tau, integrated exactly over each step with V held:
 *   omega <- a omega + (1 - a) V/k_v,  a = exp(-h/tau)
 *
 * Value references: 0 V (input), 1 omega_meas (output), 2 fail_at (s), 3 mode (Integer),
 * 4 max_step (s), 5 tau (s), 6 k_v (V/(rad/s)). fail_at, mode and max_step are tunable
 * parameters; tau and k_v are fixed (settable only before fmi2ExitInitializationMode).
 *
 * mode (the fault injected by fmi2DoStep(t, h)):
 *   0  none
 *   1  t+h > fail_at: fmi2Error (error log "injected fmi2Error at t = <t>"), nothing computed
 *   2  t+h > fail_at: integrates up to max(t, fail_at) only, fmi2Discard (warning log),
 *      fmi2LastSuccessfulTime = that time (the next step must start there)
 *   3  h > max_step: fmi2Discard (warning log), nothing computed, fmi2LastSuccessfulTime = t;
 *      shorter steps from t succeed
 *   4  t+h > fail_at: omega_meas = NaN, fmi2OK
 *
 * Checks of the master (each a logged fmi2Error): the GUID (compile-time macro GUID) and the
 * interface type at fmi2Instantiate (which then returns NULL); the calling sequence;
 * currentCommunicationPoint equal to the end of the previous step (relative tolerance 1e-9,
 * absolute 1e-9 s below 1 s); step size > 0 and finite; no step past a defined stopTime.
 * After fmi2DoStep returns fmi2Error, for whatever cause, the instance is in the error state
 * of FMI 2.0: only getters, fmi2SetFMUstate, fmi2Reset and fmi2FreeInstance are accepted.
 * After fmi2Discard it is lenient: it accepts the next step from where it stands
 * (fmi2LastSuccessfulTime) without a fmi2SetFMUstate.
 *
 * Build (build.py does it): gcc -shared -fPIC -O2 -I<fmpy>/c-code '-DGUID="{...}"' errorplant.c
 *                           -o ErrorPlant.so -lm
 * fmpy's fmi2Functions.h ignores FMI2_FUNCTION_PREFIX (fmi2FullName(name) is name), so the
 * exported symbols are the plain fmi2XXX names a binary FMU needs; it is left undefined here.
 */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef GUID
#error GUID undefined: compile with -DGUID='"{...}"' (the guid written to modelDescription.xml)
#endif

#define VR_V 0
#define VR_OMEGA 1
#define VR_FAIL_AT 2
#define VR_MODE 3
#define VR_MAX_STEP 4
#define VR_TAU 5
#define VR_KV 6

#define TIME_RTOL 1e-9

typedef enum { INSTANTIATED, INITIALIZATION_MODE, STEP_MODE, TERMINATED, ERROR_STATE } Phase;

static const char *PHASE_NAME[] = {"instantiated", "initialization mode", "step mode",
                                   "terminated", "error"};

/* Everything fmi2GetFMUstate saves and fmi2SetFMUstate restores. */
#define STATE_MAGIC 0x45525250u /* "ERRP": marks a live State of ours */

typedef struct {
    unsigned magic;
    Phase phase;
    fmi2Real V, omega, fail_at, max_step, tau, k_v;
    fmi2Integer mode;
    fmi2Real start_time, stop_time;
    fmi2Boolean stop_time_defined;
    fmi2Real time;                 /* end of the last successful step: where the next starts */
    fmi2Real last_successful_time; /* fmi2GetRealStatus(fmi2LastSuccessfulTime) */
    fmi2Status last_step_status;   /* fmi2GetStatus(fmi2DoStepStatus) */
} State;

typedef struct {
    fmi2CallbackFunctions cb;
    fmi2String name;
    fmi2Boolean logging_on;
    State s;
} Instance;

static const char *CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                   "logCalls"};

/* ------------------------------------------------------------------ logging */

/* The message is formatted here and handed over as a format without arguments: '%' doubled. */
static void vlog_to(const fmi2CallbackFunctions *cb, fmi2String name, fmi2Status status,
                    const char *category, const char *fmt, va_list ap) {
    char text[512], escaped[1024];
    size_t i, j = 0;
    if (cb == NULL || cb->logger == NULL) return;
    vsnprintf(text, sizeof text, fmt, ap);
    for (i = 0; text[i] != '\0' && j < sizeof escaped - 2; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    cb->logger(cb->componentEnvironment, name ? name : "?", status, category, escaped);
}

static void log_to(const fmi2CallbackFunctions *cb, fmi2String name, fmi2Status status,
                   const char *category, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_to(cb, name, status, category, fmt, ap);
    va_end(ap);
}

static void logmsg(Instance *m, fmi2Status status, const char *fmt, ...) {
    const char *category = status == fmi2Warning ? "logStatusWarning"
                           : status == fmi2Discard ? "logStatusDiscard"
                           : status >= fmi2Error   ? "logStatusError"
                                                   : "logCalls";
    va_list ap;
    if (status == fmi2OK && !m->logging_on) return; /* warnings and errors: always */
    va_start(ap, fmt);
    vlog_to(&m->cb, m->name, status, category, fmt, ap);
    va_end(ap);
}

/* Log an error and return fmi2Error (the phase is left as it is). */
static fmi2Status fail(Instance *m, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_to(&m->cb, m->name, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
    return fmi2Error;
}

/* Is the call allowed in the current phase? (mask: bit per Phase) */
#define IN(p) (1u << (p))
#define ANY_PHASE (IN(INSTANTIATED) | IN(INITIALIZATION_MODE) | IN(STEP_MODE) | IN(TERMINATED) \
                   | IN(ERROR_STATE))
#define CHECK(c, fname, mask)                                                             \
    Instance *m = (Instance *)(c);                                                        \
    if (m == NULL) return fmi2Error;                                                      \
    if (!((mask) & IN(m->s.phase)))                                                       \
        return fail(m, "%s: not allowed in the %s state", fname, PHASE_NAME[m->s.phase]);

#define NOT_NULL(fname, p) \
    if ((p) == NULL) return fail(m, "%s: argument %s is NULL", fname, #p);

/* ------------------------------------------------------------------ life cycle */

static void set_start_values(State *s) {
    memset(s, 0, sizeof *s);
    s->magic = STATE_MAGIC;
    s->phase = INSTANTIATED;
    s->V = 0.0;
    s->omega = 0.0;
    s->fail_at = 1e9;
    s->mode = 0;
    s->max_step = 1e9;
    s->tau = 0.036;
    s->k_v = 1.4067;
    s->last_step_status = fmi2OK;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    size_t i, k;
    CHECK(c, "fmi2SetDebugLogging", ANY_PHASE)
    for (i = 0; i < nCategories; i++) {
        int known = 0;
        for (k = 0; k < sizeof CATEGORIES / sizeof CATEGORIES[0]; k++)
            if (categories[i] && strcmp(categories[i], CATEGORIES[k]) == 0) known = 1;
        if (!known)
            return fail(m, "fmi2SetDebugLogging: unknown log category '%s'",
                        categories[i] ? categories[i] : "(null)");
    }
    m->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *m;
    char *name;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL)
        return NULL;
    if (instanceName == NULL || instanceName[0] == '\0') {
        log_to(functions, "?", fmi2Error, "logStatusError",
               "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        log_to(functions, instanceName, fmi2Error, "logStatusError",
               "fmi2Instantiate: ErrorPlant supports Co-Simulation only (fmuType = %d)",
               (int)fmuType);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, GUID) != 0) {
        log_to(functions, instanceName, fmi2Error, "logStatusError",
               "fmi2Instantiate: wrong GUID '%s', the binary was compiled for '%s'",
               fmuGUID ? fmuGUID : "(null)", GUID);
        return NULL;
    }
    m = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    name = (char *)functions->allocateMemory(strlen(instanceName) + 1, 1);
    if (m == NULL || name == NULL) {
        log_to(functions, instanceName, fmi2Error, "logStatusError",
               "fmi2Instantiate: out of memory");
        if (m) functions->freeMemory(m);
        if (name) functions->freeMemory(name);
        return NULL;
    }
    strcpy(name, instanceName);
    m->cb = *functions;
    m->name = name;
    m->logging_on = loggingOn;
    set_start_values(&m->s);
    logmsg(m, fmi2OK, "fmi2Instantiate: GUID %s", GUID);
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *m = (Instance *)c;
    fmi2CallbackFreeMemory free_memory;
    if (m == NULL) return;
    free_memory = m->cb.freeMemory;
    free_memory((void *)m->name);
    free_memory(m);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    CHECK(c, "fmi2SetupExperiment", IN(INSTANTIATED))
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime))
        return fail(m, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(m, "fmi2SetupExperiment: stopTime = %g < startTime = %g", stopTime, startTime);
    m->s.start_time = startTime;
    m->s.stop_time_defined = stopTimeDefined;
    m->s.stop_time = stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK(c, "fmi2EnterInitializationMode", IN(INSTANTIATED))
    m->s.phase = INITIALIZATION_MODE;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK(c, "fmi2ExitInitializationMode", IN(INITIALIZATION_MODE))
    m->s.time = m->s.last_successful_time = m->s.start_time;
    m->s.phase = STEP_MODE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK(c, "fmi2Terminate", IN(STEP_MODE))
    m->s.phase = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK(c, "fmi2Reset", ANY_PHASE)
    set_start_values(&m->s);
    return fmi2OK;
}

/* ------------------------------------------------------------------ values */

#define NOT_AFTER_END (IN(INSTANTIATED) | IN(INITIALIZATION_MODE) | IN(STEP_MODE))
#define BEFORE_STEPPING (IN(INSTANTIATED) | IN(INITIALIZATION_MODE))

/* Getters are allowed in every phase (after fmi2Error: for debugging only, says FMI 2.0). */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    size_t i;
    CHECK(c, "fmi2GetReal", ANY_PHASE)
    if (nvr > 0) { NOT_NULL("fmi2GetReal", vr) NOT_NULL("fmi2GetReal", value) }
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_V: value[i] = m->s.V; break;
        case VR_OMEGA: value[i] = m->s.omega; break;
        case VR_FAIL_AT: value[i] = m->s.fail_at; break;
        case VR_MAX_STEP: value[i] = m->s.max_step; break;
        case VR_TAU: value[i] = m->s.tau; break;
        case VR_KV: value[i] = m->s.k_v; break;
        default: return fail(m, "fmi2GetReal: no Real variable with value reference %u", vr[i]);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    size_t i;
    CHECK(c, "fmi2GetInteger", ANY_PHASE)
    if (nvr > 0) { NOT_NULL("fmi2GetInteger", vr) NOT_NULL("fmi2GetInteger", value) }
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_MODE)
            return fail(m, "fmi2GetInteger: no Integer variable with value reference %u", vr[i]);
        value[i] = m->s.mode;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    CHECK(c, "fmi2GetBoolean", ANY_PHASE)
    (void)value;
    if (nvr > 0)
        return fail(m, "fmi2GetBoolean: no Boolean variable with value reference %u", vr[0]);
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    CHECK(c, "fmi2GetString", ANY_PHASE)
    (void)value;
    if (nvr > 0)
        return fail(m, "fmi2GetString: no String variable with value reference %u", vr[0]);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    size_t i;
    CHECK(c, "fmi2SetReal", NOT_AFTER_END)
    if (nvr > 0) { NOT_NULL("fmi2SetReal", vr) NOT_NULL("fmi2SetReal", value) }
    for (i = 0; i < nvr; i++) { /* check all first: a failing call changes nothing */
        fmi2Real x = value[i];
        switch (vr[i]) {
        case VR_V: case VR_FAIL_AT: case VR_MAX_STEP: break;
        case VR_OMEGA: return fail(m, "fmi2SetReal: omega_meas is an output, it cannot be set");
        case VR_TAU: case VR_KV:
            if (!(BEFORE_STEPPING & IN(m->s.phase)))
                return fail(m, "fmi2SetReal: %s is a fixed parameter, not settable in step mode",
                            vr[i] == VR_TAU ? "tau" : "k_v");
            if (!isfinite(x) || (vr[i] == VR_TAU ? x <= 0.0 : x == 0.0))
                return fail(m, "fmi2SetReal: %s = %g is invalid", vr[i] == VR_TAU ? "tau" : "k_v", x);
            break;
        default: return fail(m, "fmi2SetReal: no Real variable with value reference %u", vr[i]);
        }
    }
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_V: m->s.V = value[i]; break;
        case VR_FAIL_AT: m->s.fail_at = value[i]; break;
        case VR_MAX_STEP: m->s.max_step = value[i]; break;
        case VR_TAU: m->s.tau = value[i]; break;
        case VR_KV: m->s.k_v = value[i]; break;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    size_t i;
    CHECK(c, "fmi2SetInteger", NOT_AFTER_END)
    if (nvr > 0) { NOT_NULL("fmi2SetInteger", vr) NOT_NULL("fmi2SetInteger", value) }
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_MODE)
            return fail(m, "fmi2SetInteger: no Integer variable with value reference %u", vr[i]);
        if (value[i] < 0 || value[i] > 4)
            return fail(m, "fmi2SetInteger: mode = %d is not one of 0..4", value[i]);
    }
    for (i = 0; i < nvr; i++) m->s.mode = value[i];
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    CHECK(c, "fmi2SetBoolean", NOT_AFTER_END)
    (void)value;
    if (nvr > 0)
        return fail(m, "fmi2SetBoolean: no Boolean variable with value reference %u", vr[0]);
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    CHECK(c, "fmi2SetString", NOT_AFTER_END)
    (void)value;
    if (nvr > 0)
        return fail(m, "fmi2SetString: no String variable with value reference %u", vr[0]);
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK(c, "fmi2GetFMUstate", ANY_PHASE & ~IN(ERROR_STATE))
    if (FMUstate == NULL) return fail(m, "fmi2GetFMUstate: FMUstate is NULL");
    if (*FMUstate != NULL && ((State *)*FMUstate)->magic != STATE_MAGIC)
        return fail(m, "fmi2GetFMUstate: *FMUstate is neither NULL nor a live FMU state");
    if (*FMUstate == NULL) { /* else: a state of ours to overwrite */
        *FMUstate = m->cb.allocateMemory(1, sizeof(State));
        if (*FMUstate == NULL) return fail(m, "fmi2GetFMUstate: out of memory");
    }
    memcpy(*FMUstate, &m->s, sizeof(State));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    CHECK(c, "fmi2SetFMUstate", ANY_PHASE)
    if (FMUstate == NULL || ((State *)FMUstate)->magic != STATE_MAGIC)
        return fail(m, "fmi2SetFMUstate: not a live FMU state of ErrorPlant (freed already?)");
    memcpy(&m->s, FMUstate, sizeof(State));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK(c, "fmi2FreeFMUstate", ANY_PHASE)
    if (FMUstate != NULL && *FMUstate != NULL) {
        if (((State *)*FMUstate)->magic != STATE_MAGIC)
            return fail(m, "fmi2FreeFMUstate: not a live FMU state of ErrorPlant (freed twice?)");
        ((State *)*FMUstate)->magic = 0;
        m->cb.freeMemory(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    CHECK(c, "fmi2SerializedFMUstateSize", ANY_PHASE)
    (void)FMUstate;
    (void)size;
    return fail(m, "fmi2SerializedFMUstateSize: not supported (canSerializeFMUstate = false)");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    CHECK(c, "fmi2SerializeFMUstate", ANY_PHASE)
    (void)FMUstate;
    (void)serializedState;
    (void)size;
    return fail(m, "fmi2SerializeFMUstate: not supported (canSerializeFMUstate = false)");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    CHECK(c, "fmi2DeSerializeFMUstate", ANY_PHASE)
    (void)serializedState;
    (void)size;
    (void)FMUstate;
    return fail(m, "fmi2DeSerializeFMUstate: not supported (canSerializeFMUstate = false)");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    CHECK(c, "fmi2GetDirectionalDerivative", ANY_PHASE)
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown;
    (void)dvKnown; (void)dvUnknown;
    return fail(m, "fmi2GetDirectionalDerivative: not supported");
}

/* ------------------------------------------------------------------ Model Exchange: none */

#define NO_ME(fname)                                                                     \
    Instance *m = (Instance *)c;                                                         \
    if (m == NULL) return fmi2Error;                                                     \
    return fail(m, "%s: ErrorPlant supports Co-Simulation only", fname);

fmi2Status fmi2EnterEventMode(fmi2Component c) { NO_ME("fmi2EnterEventMode") }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    (void)eventInfo;
    NO_ME("fmi2NewDiscreteStates")
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { NO_ME("fmi2EnterContinuousTimeMode") }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    NO_ME("fmi2CompletedIntegratorStep")
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    (void)time;
    NO_ME("fmi2SetTime")
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    (void)x; (void)nx;
    NO_ME("fmi2SetContinuousStates")
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    (void)derivatives; (void)nx;
    NO_ME("fmi2GetDerivatives")
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators; (void)ni;
    NO_ME("fmi2GetEventIndicators")
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)x; (void)nx;
    NO_ME("fmi2GetContinuousStates")
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    (void)x_nominal; (void)nx;
    NO_ME("fmi2GetNominalsOfContinuousStates")
}

/* ------------------------------------------------------------------ Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    CHECK(c, "fmi2SetRealInputDerivatives", ANY_PHASE)
    (void)vr; (void)nvr; (void)order; (void)value;
    return fail(m, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs = false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    CHECK(c, "fmi2GetRealOutputDerivatives", ANY_PHASE)
    (void)vr; (void)nvr; (void)order; (void)value;
    return fail(m, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)");
}

static void integrate(State *s, fmi2Real h) {
    fmi2Real one_minus_a = -expm1(-h / s->tau); /* 1 - exp(-h/tau), accurate for small h */
    s->omega = (1.0 - one_minus_a) * s->omega + one_minus_a * s->V / s->k_v;
}

static fmi2Status step(Instance *m, fmi2Real t, fmi2Real h) {
    State *s = &m->s;
    fmi2Real end = t + h;

    if (!isfinite(t) || !isfinite(h) || !(h > 0.0))
        return fail(m, "fmi2DoStep: invalid step (currentCommunicationPoint = %.17g, "
                       "communicationStepSize = %.17g): the step size must be > 0", t, h);
    if (fabs(t - s->time) > TIME_RTOL * fmax(1.0, fabs(s->time)))
        return fail(m, "fmi2DoStep: currentCommunicationPoint = %.17g, expected %.17g "
                       "(the end of the previous step)", t, s->time);
    if (s->stop_time_defined && end > s->stop_time + TIME_RTOL * fmax(1.0, fabs(s->stop_time)))
        return fail(m, "fmi2DoStep: step to t = %.17g past stopTime = %.17g", end, s->stop_time);

    if (s->mode == 1 && end > s->fail_at) return fail(m, "injected fmi2Error at t = %g", t);
    if (s->mode == 2 && end > s->fail_at) {
        fmi2Real reached = t < s->fail_at ? s->fail_at : t;
        if (reached > t) integrate(s, reached - t);
        s->time = s->last_successful_time = reached;
        logmsg(m, fmi2Warning, "injected fmi2Discard: step from t = %g to %g stopped at %g",
               t, end, reached);
        return fmi2Discard;
    }
    if (s->mode == 3 && h > s->max_step) {
        s->last_successful_time = t;
        logmsg(m, fmi2Warning, "injected fmi2Discard: step size %g > max_step = %g at t = %g",
               h, s->max_step, t);
        return fmi2Discard;
    }
    integrate(s, h);
    if (s->mode == 4 && end > s->fail_at) s->omega = NAN;
    s->time = s->last_successful_time = end;
    logmsg(m, fmi2OK, "fmi2DoStep(%g, %g): omega_meas = %g", t, h, s->omega);
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    CHECK(c, "fmi2DoStep", IN(STEP_MODE))
    (void)noSetFMUStatePriorToCurrentPoint;
    m->s.last_step_status = step(m, currentCommunicationPoint, communicationStepSize);
    if (m->s.last_step_status == fmi2Error) m->s.phase = ERROR_STATE; /* whatever the cause */
    return m->s.last_step_status;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    CHECK(c, "fmi2CancelStep", ANY_PHASE)
    return fail(m, "fmi2CancelStep: fmi2DoStep is never asynchronous (it never returns fmi2Pending)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    CHECK(c, "fmi2GetStatus", ANY_PHASE)
    NOT_NULL("fmi2GetStatus", value)
    if (s != fmi2DoStepStatus) return fmi2Discard;
    *value = m->s.last_step_status;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK(c, "fmi2GetRealStatus", ANY_PHASE)
    NOT_NULL("fmi2GetRealStatus", value)
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = m->s.last_successful_time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    CHECK(c, "fmi2GetIntegerStatus", ANY_PHASE)
    NOT_NULL("fmi2GetIntegerStatus", value)
    (void)s;
    (void)value;
    return fmi2Discard; /* FMI 2.0 defines no Integer status */
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK(c, "fmi2GetBooleanStatus", ANY_PHASE)
    NOT_NULL("fmi2GetBooleanStatus", value)
    if (s != fmi2Terminated) return fmi2Discard;
    *value = fmi2False; /* the slave never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    CHECK(c, "fmi2GetStringStatus", ANY_PHASE)
    NOT_NULL("fmi2GetStringStatus", value)
    (void)s;
    (void)value;
    return fmi2Discard; /* fmi2PendingStatus: never pending */
}
