/* pi_core.h: the PI baseline with fixed gains, integrating over the real elapsed interval.
 *
 * The same controller as emc_fmu/pi.py, operation for operation:
 *   e(k) = r(k) - y(k),  I(k) = I(k-1) + Ki h e(k) (h: the interval really elapsed),
 *   u(k) = sat(Kp e(k) + I(k)),
 * with conditional integration against wind-up (the integral never exceeds the limit and is
 * not advanced when that would push a saturated command further out). A lost measurement
 * (y_valid = 0) is replaced by the last one received.
 *
 * C99; no heap, no I/O, no global state; <math.h> only.
 */
#ifndef EMC_PI_CORE_H
#define EMC_PI_CORE_H

#include <stdint.h>

#include "core_problem.h"

typedef struct {
    double kp;          /* proportional gain, V/(rad/s) (>= 0) */
    double ki;          /* integral gain, V/rad (>= 0) */
    double supply_v;    /* command limit, V (> 0) */
} pi_params;

typedef struct {
    pi_params p;
    core_problem problem;
    int32_t started;
    double t_last, y_last;
    double e, u_p, u_i, u_trk, u;
    int32_t n_updates, n_lost;
} pi_controller;

void pi_default_params(pi_params *p);
core_code pi_check_params(const pi_params *p, core_problem *why);
core_code pi_init(pi_controller *c, const pi_params *p, core_problem *why);
void pi_reset(pi_controller *c);
/* As emc_update: *u gets the command; on failure nothing changes and c->problem says why. */
core_code pi_update(pi_controller *c, double t_s, double y, double r, int y_valid, double *u);

#endif
