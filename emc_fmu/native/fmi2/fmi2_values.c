/* fmi2_values.c: fmi2Get* and fmi2Set* of a native EMC FMU.
 *
 * Every call checks its value references (known, of the call's type) and refuses NULL arrays
 * before touching anything. Inputs may be set at any time, parameters until initialization;
 * setting an output or a fixed parameter later is a failure, as in the pythonfmu kind (the
 * value is kept, and every later step is refused until fmi2Reset). Values are stored as given:
 * a NaN input is refused by the step that would use it.
 */
#include <stdio.h>

#include "fmi2_layer.h"

static const char *type_name(char t) {
    switch (t) {
    case VAR_REAL: return "a Real";
    case VAR_INTEGER: return "an Integer";
    case VAR_BOOLEAN: return "a Boolean";
    case 'S': return "a String";
    default: return "not a known";
    }
}

fmi2Status check_vrs(const instance *c, const char *call, char t, const fmi2ValueReference vr[],
                     size_t nvr, const void *value) {
    size_t i;
    if (nvr == 0) return fmi2OK;
    if (!vr || !value)
        return refuse(c, fmi2Error, "%s with nvr = %lu but vr = %p, value = %p: expected two"
                      " arrays of nvr elements", call, (unsigned long)nvr, (const void *)vr, value);
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= N_VARIABLES || VARIABLES[vr[i]].type != t) {
            char actual = vr[i] < N_VARIABLES ? VARIABLES[vr[i]].type : '-';
            return refuse(c, fmi2Error, "%s: vr[%lu] = %u is %s variable of %s: expected the value"
                          " reference of %s variable", call, (unsigned long)i, vr[i],
                          type_name(actual), MODEL_NAME, type_name(t));
        }
    }
    return fmi2OK;
}

#define GETTER(fn, letter, ctype, array, convert)                                           \
    FMI2_Export fmi2Status fn(fmi2Component component, const fmi2ValueReference vr[],      \
                              size_t nvr, ctype value[]) {                                 \
        size_t i;                                                                          \
        fmi2Status checked;                                                                \
        ENTER(0);                                                                          \
        if ((checked = check_vrs(c, #fn, letter, vr, nvr, value)) != fmi2OK) return checked; \
        for (i = 0; i < nvr; i++) value[i] = convert(c->s->array[vr[i]]);                  \
        return fmi2OK;                                                                     \
    }

#define AS_IS(x) (x)
#define AS_BOOLEAN(x) ((x) ? fmi2True : fmi2False)
GETTER(fmi2GetReal, VAR_REAL, fmi2Real, real, AS_IS)
GETTER(fmi2GetInteger, VAR_INTEGER, fmi2Integer, integer, AS_IS)
GETTER(fmi2GetBoolean, VAR_BOOLEAN, fmi2Boolean, integer, AS_BOOLEAN)

FMI2_Export fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[],
                                     size_t nvr, fmi2String value[]) {
    ENTER(0);
    return check_vrs(c, "fmi2GetString", 'S', vr, nvr, value);   /* there are none */
}

/* What a setter may change: inputs always, parameters until initialized. */
static int settable(const instance *c, fmi2ValueReference vr) {
    const model_variable *v = &VARIABLES[vr];
    return v->causality == CAUSALITY_INPUT
           || (v->causality == CAUSALITY_PARAMETER && !c->s->initialized);
}

/* A refused set is a failure, as in the pythonfmu kind; text and old are the new and the kept
 * value as Python writes them (formatted only on this path). */
static fmi2Status refuse_set(instance *c, fmi2ValueReference vr, const char *text,
                             const char *old) {
    const model_variable *v = &VARIABLES[vr];
    if (v->causality == CAUSALITY_OUTPUT)
        return fail(c, "set %s = %s: %s is an output and cannot be set", v->name, text, v->name);
    return fail(c, "set %s = %s: the parameter is fixed and was set after initialization (it"
                " keeps %s)", v->name, text, old);
}

static const char *int_text(fmi2Integer x, char buf[32]) {
    snprintf(buf, 32, "%d", (int)x);
    return buf;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[],
                                   size_t nvr, const fmi2Real value[]) {
    char a[32], b[32];
    fmi2Status status;
    size_t i;
    ENTER(0);
    if ((status = check_vrs(c, "fmi2SetReal", VAR_REAL, vr, nvr, value)) != fmi2OK) return status;
    for (i = 0; i < nvr; i++) {
        if (settable(c, vr[i]))
            c->s->real[vr[i]] = value[i];
        else
            status = refuse_set(c, vr[i], py_repr(value[i], a), py_repr(c->s->real[vr[i]], b));
    }
    return status;
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[],
                                      size_t nvr, const fmi2Integer value[]) {
    char a[32], b[32];
    fmi2Status status;
    size_t i;
    ENTER(0);
    if ((status = check_vrs(c, "fmi2SetInteger", VAR_INTEGER, vr, nvr, value)) != fmi2OK)
        return status;
    for (i = 0; i < nvr; i++) {
        if (settable(c, vr[i]))
            c->s->integer[vr[i]] = value[i];
        else
            status = refuse_set(c, vr[i], int_text(value[i], a), int_text(c->s->integer[vr[i]], b));
    }
    return status;
}

FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[],
                                      size_t nvr, const fmi2Boolean value[]) {
    fmi2Status status;
    size_t i;
    ENTER(0);
    if ((status = check_vrs(c, "fmi2SetBoolean", VAR_BOOLEAN, vr, nvr, value)) != fmi2OK)
        return status;
    for (i = 0; i < nvr; i++) {
        if (settable(c, vr[i]))
            c->s->integer[vr[i]] = value[i] != fmi2False;
        else
            status = refuse_set(c, vr[i], value[i] ? "True" : "False",
                                c->s->integer[vr[i]] ? "True" : "False");
    }
    return status;
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[],
                                     size_t nvr, const fmi2String value[]) {
    ENTER(0);
    return check_vrs(c, "fmi2SetString", 'S', vr, nvr, value);   /* there are none */
}

