/* fmi2_layer.h: the instance of a native EMC FMU, shared by the files of the FMI 2.0 layer.
 *
 * An instance holds the host's callbacks, its logging wishes and one fmu_state: everything the
 * FMU remembers (variable values, the model's core, the time bookkeeping, a failure), in one
 * block that fmi2GetFMUstate copies, fmi2SetFMUstate restores and fmi2SerializeFMUstate writes
 * out as it is. The layer mirrors emc_fmu/fmi/base.py (the pythonfmu kind) call for call and
 * message for message.
 */
#ifndef EMC_NATIVE_FMI2_LAYER_H
#define EMC_NATIVE_FMI2_LAYER_H

#include <stddef.h>
#include <stdint.h>

#include "fmi2Functions.h"
#include "model.h"
#include "model_config.h"

#define FAILURE_TEXT 1024       /* longest failure kept for later messages */
#define MESSAGE_TEXT 2048       /* longest message handed to the host */
#define STATE_MAGIC 0x4e434d45u /* "EMCN" */
#define STATE_VERSION 1u
#define GUID_TEXT 48

/* Everything an instance remembers. The model's core follows in `model` (model_state_size
 * bytes); magic, version, size and guid let a serialised state be recognised. */
typedef struct {
    uint32_t magic, version;
    uint64_t size;                  /* bytes of this block, the model's core included */
    char guid[GUID_TEXT];
    double real[N_VARIABLES];       /* values of the Real variables, by value reference */
    int32_t integer[N_VARIABLES];   /* values of the Integer and Boolean variables */
    double start_time;              /* fmi2SetupExperiment's startTime */
    double t_next;                  /* end of the previous step (has_t_next) */
    int32_t has_t_next;
    int32_t initialized;            /* fmi2ExitInitializationMode succeeded */
    int32_t built;                  /* the model's core exists */
    int32_t failed;                 /* refuse every step until fmi2Reset */
    char failure[FAILURE_TEXT];
    double model[];                 /* the model's core */
} fmu_state;

typedef struct {
    char *name;
    fmi2CallbackFunctions host;
    int logging;                    /* the host wants messages below fmi2Error */
    unsigned categories;            /* of these categories (bit per LOG_CATEGORIES entry; 0: all) */
    fmu_state *s;
} instance;

/* The interface table (model_config.h's MODEL_VARIABLES), by value reference. */
EMC_INTERNAL extern const model_variable VARIABLES[N_VARIABLES];

/* The first line of every FMI function on an instance: c is the instance (a NULL component is
 * fmi2Error, there is nobody to tell why); `unused` names an argument the function ignores. */
#define ENTER(unused)                                                                        \
    instance *c = (instance *)component;                                                     \
    if (!c) return fmi2Error;                                                                \
    (void)(unused)

#define N_LOG_CATEGORIES 5
EMC_INTERNAL extern const char *const LOG_CATEGORIES[N_LOG_CATEGORIES];

/* Bytes of an fmu_state of this FMU. */
EMC_INTERNAL size_t state_bytes(void);
/* Every value at its start value, no model, not initialized (instantiate and reset). */
EMC_INTERNAL void state_clear(fmu_state *s);

/* Messages (fmi2_messages.c). Each is prefixed with the instance name, as the pythonfmu kind
 * does, and handed to the host's logger as finished text ('%' doubled, no arguments). */
EMC_INTERNAL void deliver(const instance *c, fmi2Status status, const char *text);
EMC_INTERNAL fmi2Status refuse(const instance *c, fmi2Status status, const char *fmt, ...);
/* Log an error and keep it as the failure that refuses every further step until reset. */
EMC_INTERNAL fmi2Status fail(instance *c, const char *fmt, ...);
/* Python's repr() of a float and format(x, '.16g'): the messages read as the Python ones. */
EMC_INTERNAL const char *py_repr(double x, char buf[32]);
EMC_INTERNAL const char *py_g16(double x, char buf[32]);
/* The text of a core's problem, as the Python models word it. */
EMC_INTERNAL void problem_text(const core_problem *p, char *out, size_t n);
/* Python's math.isclose(a, b, rel_tol=rel, abs_tol=abs). */
EMC_INTERNAL int py_isclose(double a, double b, double rel, double abs_tol);

/* Check a value-reference array for a getter or setter of type t (fmi2_values.c). */
EMC_INTERNAL fmi2Status check_vrs(const instance *c, const char *call, char t,
                                  const fmi2ValueReference vr[], size_t nvr, const void *value);

#endif
