/* fmi2_cs.c: the FMI 2.0 co-simulation functions of a native EMC FMU, written once for all.
 *
 * Call for call the behaviour of the pythonfmu kind (emc_fmu/fmi/base.py behind its status
 * shim):
 *  - fmi2DoStep checks the master: the instance is initialized, the step size is finite and
 *    > 0, currentCommunicationPoint is the end of the previous step (or the start time) within
 *    rel 1e-9 / abs 1e-12; the model checks its inputs. A refused step is fmi2Error, names the
 *    values and changes nothing, so the master may correct it and go on;
 *  - an output set, a fixed parameter set after initialization, a non-finite start time or a
 *    parameter out of range at fmi2ExitInitializationMode is a failure: fmi2Error, and every
 *    later step is refused until fmi2Reset;
 *  - value references are checked (known, of the type of the call) and NULL arrays refused
 *    (fmi2_values.c);
 *  - nothing is ever fmi2Fatal but running out of memory at fmi2Instantiate.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_layer.h"

const model_variable VARIABLES[N_VARIABLES] = MODEL_VARIABLES;

#define TIME_REL_TOL 1e-9
#define TIME_ABS_TOL 1e-12

size_t state_bytes(void) {
    size_t model = (model_state_size + sizeof(double) - 1) / sizeof(double) * sizeof(double);
    return sizeof(fmu_state) + model;
}

void state_clear(fmu_state *s) {
    size_t i;
    memset(s, 0, state_bytes());
    s->magic = STATE_MAGIC;
    s->version = STATE_VERSION;
    s->size = (uint64_t)state_bytes();
    strncpy(s->guid, MODEL_GUID, sizeof s->guid - 1);
    for (i = 0; i < N_VARIABLES; i++) {
        s->real[i] = VARIABLES[i].start_real;
        s->integer[i] = VARIABLES[i].start_int;
    }
}

/* ------------------------------------------------------------------ version, instance */

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

static fmi2Component refuse_instantiate(const fmi2CallbackFunctions *functions, const char *name,
                                        fmi2Status status, const char *text) {
    instance host_only;
    memset(&host_only, 0, sizeof host_only);
    host_only.host = *functions;
    host_only.name = (char *)name;
    deliver(&host_only, status, text);
    return NULL;
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn) {
    char text[MESSAGE_TEXT];
    const char *name = instanceName ? instanceName : "";
    instance *c;
    (void)fmuResourceLocation;      /* a native FMU needs no resources */
    (void)visible;
    if (!functions) return NULL;    /* nothing to report with */
    if (!instanceName || !*instanceName) {
        snprintf(text, sizeof text, "fmi2Instantiate: instanceName = %s: expected a non-empty"
                 " string", instanceName ? "\"\"" : "NULL");
        return refuse_instantiate(functions, name, fmi2Error, text);
    }
    if (fmuType != fmi2CoSimulation) {
        snprintf(text, sizeof text, "%s: fmi2Instantiate: fmuType = %d: expected fmi2CoSimulation"
                 " (%d): %s is a co-simulation FMU", name, (int)fmuType, (int)fmi2CoSimulation,
                 MODEL_NAME);
        return refuse_instantiate(functions, name, fmi2Error, text);
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        snprintf(text, sizeof text, "%s: fmi2Instantiate: fmuGUID = %s: expected %s (the guid of"
                 " this FMU's modelDescription.xml)", name, fmuGUID ? fmuGUID : "NULL", MODEL_GUID);
        return refuse_instantiate(functions, name, fmi2Error, text);
    }
    c = (instance *)calloc(1, sizeof *c);
    if (c) c->name = (char *)malloc(strlen(name) + 1);
    if (c && c->name) c->s = (fmu_state *)calloc(1, state_bytes());
    if (!c || !c->name || !c->s) {
        if (c) { free(c->name); free(c); }
        snprintf(text, sizeof text, "%s: fmi2Instantiate: out of memory", name);
        return refuse_instantiate(functions, name, fmi2Fatal, text);
    }
    strcpy(c->name, name);
    c->host = *functions;
    c->logging = loggingOn != fmi2False;
    state_clear(c->s);
    return c;
}

FMI2_Export void fmi2FreeInstance(fmi2Component component) {
    instance *c = (instance *)component;
    if (!c) return;
    free(c->s);
    free(c->name);
    free(c);
}

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn,
                                           size_t nCategories, const fmi2String categories[]) {
    unsigned wanted = 0;
    size_t i, k;
    ENTER(0);
    if (nCategories > 0 && !categories)
        return refuse(c, fmi2Error, "fmi2SetDebugLogging with nCategories = %lu but categories ="
                      " NULL", (unsigned long)nCategories);
    for (i = 0; i < nCategories; i++) {
        for (k = 0; k < N_LOG_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], LOG_CATEGORIES[k]) == 0) break;
        if (k == N_LOG_CATEGORIES)
            return refuse(c, fmi2Error, "fmi2SetDebugLogging: categories[%lu] = %s: expected one of"
                          " logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal,"
                          " logAll", (unsigned long)i, categories[i] ? categories[i] : "NULL");
        wanted |= 1u << k;
    }
    c->logging = loggingOn != fmi2False;
    c->categories = c->logging ? wanted : 0;
    return fmi2OK;
}

/* ------------------------------------------------------------------ life cycle */

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined,
                                           fmi2Real tolerance, fmi2Real startTime,
                                           fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    char a[32];
    ENTER(0);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!isfinite(startTime))
        return fail(c, "setupExperiment: startTime = %s: expected a finite time",
                    py_repr(startTime, a));
    c->s->start_time = startTime;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    ENTER(0);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    char why_text[FAILURE_TEXT];
    core_problem why;
    fmu_state *s;
    ENTER(0);
    s = c->s;
    memset(&why, 0, sizeof why);
    if (model_build(s->model, s->real, s->integer, &why) != CORE_OK) {
        problem_text(&why, why_text, sizeof why_text);
        return fail(c, "exitInitializationMode: parameter out of range: %s", why_text);
    }
    s->built = 1;
    model_outputs(s->model, s->real, s->integer);
    s->initialized = 1;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component component) {
    ENTER(0);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component component) {
    ENTER(0);
    state_clear(c->s);
    return fmi2OK;
}

/* ------------------------------------------------------------------ stepping */

/* Why the master's doStep cannot be taken (text in why), or 0 to take it. */
static int check_step(const fmu_state *s, double t, double h, char *why, size_t n) {
    char a[32], b[32], d[32];
    double expected;
    if (!s->initialized) {
        snprintf(why, n, "the FMU is not initialized (call fmi2ExitInitializationMode first)");
        return 1;
    }
    if (!(isfinite(h) && h > 0.0)) {
        snprintf(why, n, "communicationStepSize = %s: expected a finite step > 0 s", py_repr(h, a));
        return 1;
    }
    expected = s->has_t_next ? s->t_next : s->start_time;
    if (!py_isclose(t, expected, TIME_REL_TOL, TIME_ABS_TOL)) {
        snprintf(why, n, "expected currentCommunicationPoint = %s (%s) but was %s",
                 py_g16(expected, b),
                 s->has_t_next ? "the end of the previous step" : "the start time", py_g16(t, d));
        return 1;
    }
    return 0;
}

/* A refused doStep: "doStep(currentCommunicationPoint=t, communicationStepSize=h) refused: why"
 * (formatted only on this path: a step that is taken formats nothing). */
static fmi2Status refuse_step(const instance *c, double t, double h, const char *why) {
    char a[32], b[32];
    return refuse(c, fmi2Error, "doStep(currentCommunicationPoint=%s, communicationStepSize=%s)"
                  " refused: %s", py_repr(t, a), py_repr(h, b), why);
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize,
                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    char why[FAILURE_TEXT + 128];
    core_problem problem;
    fmu_state *s;
    const double t = currentCommunicationPoint, h = communicationStepSize;
    ENTER(noSetFMUStatePriorToCurrentPoint);
    s = c->s;
    if (s->failed) {
        snprintf(why, sizeof why, "the instance failed earlier (%s); fmi2Reset and initialize it"
                 " again", s->failure);
        return refuse_step(c, t, h, why);
    }
    if (check_step(s, t, h, why, sizeof why)) return refuse_step(c, t, h, why);
    if (model_step(s->model, s->real, s->integer, t, h, &problem) != CORE_OK) {
        problem_text(&problem, why, sizeof why);
        return refuse_step(c, t, h, why);
    }
    model_outputs(s->model, s->real, s->integer);
    s->t_next = t + h;
    s->has_t_next = 1;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component component) {
    ENTER(0);
    return refuse(c, fmi2Error, "fmi2CancelStep: there is no step to cancel (fmi2DoStep never"
                  " returns fmi2Pending)");
}

/* ------------------------------------------------------------------ status, derivatives */

#define NULL_VALUE(fn)                                                                      \
    if (!value) return refuse(c, fmi2Error, #fn " with value = NULL")

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind kind,
                                     fmi2Status *value) {
    ENTER(0);
    NULL_VALUE(fmi2GetStatus);
    return refuse(c, fmi2Error, "fmi2GetStatus: status kind %d is not provided (fmi2DoStep never"
                  " returns fmi2Pending)", (int)kind);
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind kind,
                                         fmi2Real *value) {
    ENTER(0);
    NULL_VALUE(fmi2GetRealStatus);
    if (kind == fmi2LastSuccessfulTime) {
        *value = c->s->has_t_next ? c->s->t_next : c->s->start_time;
        return fmi2OK;
    }
    return refuse(c, fmi2Error, "fmi2GetRealStatus: status kind %d: expected"
                  " fmi2LastSuccessfulTime (%d)", (int)kind, (int)fmi2LastSuccessfulTime);
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind kind,
                                            fmi2Integer *value) {
    ENTER(0);
    NULL_VALUE(fmi2GetIntegerStatus);
    return refuse(c, fmi2Error, "fmi2GetIntegerStatus: status kind %d is not provided", (int)kind);
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind kind,
                                            fmi2Boolean *value) {
    ENTER(0);
    NULL_VALUE(fmi2GetBooleanStatus);
    if (kind == fmi2Terminated) {
        *value = fmi2False;     /* the FMU never asks to end the simulation */
        return fmi2OK;
    }
    return refuse(c, fmi2Error, "fmi2GetBooleanStatus: status kind %d: expected fmi2Terminated"
                  " (%d)", (int)kind, (int)fmi2Terminated);
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind kind,
                                           fmi2String *value) {
    ENTER(0);
    NULL_VALUE(fmi2GetStringStatus);
    return refuse(c, fmi2Error, "fmi2GetStringStatus: status kind %d is not provided", (int)kind);
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component component,
                                                    const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown,
                                                    const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[],
                                                    fmi2Real dvUnknown[]) {
    ENTER(0);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    return refuse(c, fmi2Error, "fmi2GetDirectionalDerivative is not supported by this FMU"
                  " (canProvideDirectionalDerivative = false)");
}

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component component,
                                                   const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[],
                                                   const fmi2Real value[]) {
    ENTER(0);
    (void)vr; (void)nvr; (void)order; (void)value;
    return refuse(c, fmi2Error, "fmi2SetRealInputDerivatives is not supported by this FMU"
                  " (canInterpolateInputs = false)");
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component,
                                                    const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[]) {
    ENTER(0);
    (void)vr; (void)nvr; (void)order; (void)value;
    return refuse(c, fmi2Error, "fmi2GetRealOutputDerivatives is not supported by this FMU"
                  " (maxOutputDerivativeOrder = 0)");
}
