/* core_checks.h: the argument checks every core makes, as the Python models' errors.py does
 * (require_finite, require_positive, require_non_negative, require_negative). Each fills *why
 * (when it is not NULL) and returns the code: CORE_OK, or the core_problem.h code of the
 * message Python raises. Static inline, for the cores' .c files only.
 *
 * C99, <math.h>; no state.
 */
#ifndef EMC_CORE_CHECKS_H
#define EMC_CORE_CHECKS_H

#include <math.h>

#include "core_problem.h"

/* Fill *why (if not NULL) with the problem; return its code. */
static inline core_code core_set(core_problem *why, core_code code, const char *name, double v0,
                                 double v1, double v2, double v3)
{
    if (why != NULL) {
        why->code = code;
        why->name = name;
        why->value[0] = v0;
        why->value[1] = v1;
        why->value[2] = v2;
        why->value[3] = v3;
    }
    return code;
}

/* errors.require_finite */
static inline core_code core_finite(const char *name, double x, core_problem *why)
{
    return isfinite(x) ? CORE_OK : core_set(why, CORE_NOT_FINITE, name, x, 0.0, 0.0, 0.0);
}

/* errors.require_positive (and require_interval: the same test) */
static inline core_code core_positive(const char *name, double x, core_problem *why)
{
    if (!isfinite(x)) return core_set(why, CORE_NOT_FINITE, name, x, 0.0, 0.0, 0.0);
    return x > 0.0 ? CORE_OK : core_set(why, CORE_NOT_POSITIVE, name, x, 0.0, 0.0, 0.0);
}

/* errors.require_non_negative */
static inline core_code core_non_negative(const char *name, double x, core_problem *why)
{
    if (!isfinite(x)) return core_set(why, CORE_NOT_FINITE, name, x, 0.0, 0.0, 0.0);
    return x >= 0.0 ? CORE_OK : core_set(why, CORE_NEGATIVE, name, x, 0.0, 0.0, 0.0);
}

/* errors.require_negative: a continuous-time eigenvalue in the open left half plane */
static inline core_code core_negative(const char *name, double x, core_problem *why)
{
    if (!isfinite(x)) return core_set(why, CORE_NOT_FINITE, name, x, 0.0, 0.0, 0.0);
    return x < 0.0 ? CORE_OK : core_set(why, CORE_NOT_EIGENVALUE, name, x, 0.0, 0.0, 0.0);
}

/* The inputs of a controller's update, checked as EMCController.update and PIController.update
 * check them: t, r, and y when it is valid (a lost measurement is not looked at). */
static inline core_code core_sample(double t_s, double y, double r, int y_valid,
                                    core_problem *why)
{
    core_code code;
    if ((code = core_finite("t", t_s, why)) != CORE_OK
        || (code = core_finite("r", r, why)) != CORE_OK)
        return code;
    return y_valid ? core_finite("y", y, why) : CORE_OK;
}

#endif
