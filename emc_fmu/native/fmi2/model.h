/* model.h: what a model file gives the FMI 2.0 layer, and what the layer gives it.
 *
 * The layer (fmi2_*.c) is written once for every FMU: instances, logging, the checks of the
 * master's calls, FMU state, reset. A model file (models/<Name>.c) knows nothing of FMI: it
 * builds its core from the parameter values, advances it over a step from the input values,
 * and writes the output values. Values live in two arrays indexed by value reference, one of
 * doubles (Real variables) and one of int32 (Integer and Boolean variables); the value
 * references are the VR_<name> constants of the generated model_config.h, written by
 * `emc-fmu build --kind native` from the one interface table, emc_fmu/fmi/interface.py.
 */
#ifndef EMC_NATIVE_MODEL_H
#define EMC_NATIVE_MODEL_H

#include <stddef.h>
#include <stdint.h>

#include "core_problem.h"

/* Functions shared between the files of one FMU but not exported by its binary. */
#if defined(__GNUC__) && !defined(_WIN32)
#define EMC_INTERNAL __attribute__((visibility("hidden")))
#else
#define EMC_INTERNAL
#endif

typedef enum { VAR_REAL = 'R', VAR_INTEGER = 'I', VAR_BOOLEAN = 'B' } var_type;
typedef enum { CAUSALITY_PARAMETER = 'P', CAUSALITY_INPUT = 'U', CAUSALITY_OUTPUT = 'Y' } var_causality;

/* One row of the interface table (model_config.h's MODEL_VARIABLES). */
typedef struct {
    const char *name;
    char type;          /* var_type */
    char causality;     /* var_causality */
    double start_real;  /* start value of a Real parameter or input */
    int32_t start_int;  /* start value of an Integer or Boolean parameter or input */
} model_variable;

/* Size of the model's state (its core), in bytes; the layer keeps it inside the FMU state. */
EMC_INTERNAL extern const size_t model_state_size;

/* Build the model from the parameter values (at fmi2ExitInitializationMode). CORE_OK, or the
 * first parameter out of range in *why. */
EMC_INTERNAL core_code model_build(void *state, const double *real, const int32_t *integer,
                                   core_problem *why);

/* Advance the model over [t, t + h] with the input values. CORE_OK, or why it refused (the
 * model is then unchanged, but for CORE_TOO_MANY_EVENTS). */
EMC_INTERNAL core_code model_step(void *state, const double *real, const int32_t *integer,
                                  double t, double h, core_problem *why);

/* Write the output values of the model's present state. */
EMC_INTERNAL void model_outputs(const void *state, double *real, int32_t *integer);

#endif
