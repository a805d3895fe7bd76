/* pi_core.c: the PI baseline with fixed gains (see pi_core.h).
 *
 * A port of emc_fmu/pi.py, expression for expression (same operations, order and association;
 * min/max with the semantics of Python's builtins), so that, built without floating-point
 * contraction (-ffp-contract=off), it gives the numbers of the Python model bit for bit.
 *
 * One deliberate difference: a call that fails changes nothing. PIController.update of pi.py
 * stores a valid measurement in y_last (or counts a lost one in n_lost) before it checks the
 * elapsed interval, so a TimingError there leaves those two changed; this core leaves them
 * as they were, as pi_core.h promises.
 *
 * C99; no heap, no I/O, no global mutable state.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "core_checks.h"
#include "core_problem.h"
#include "pi_core.h"

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

/* min(max(x, -limit), limit) with Python's semantics (max(a, b) is b only when b > a) */
static double pi_clip(double x, double limit)
{
    if (-limit > x)
        x = -limit;
    if (limit < x)
        x = limit;
    return x;
}

void pi_default_params(pi_params *p)
{
    p->kp = 1.35;       /* constants.PI_KP, V/(rad/s) */
    p->ki = 11.25;      /* constants.PI_KI, V/rad */
    p->supply_v = 12.0; /* constants.SUPPLY_V, V */
}

core_code pi_check_params(const pi_params *p, core_problem *why)
{
    core_code code;
    if ((code = core_non_negative("Kp", p->kp, why)) != CORE_OK
        || (code = core_non_negative("Ki", p->ki, why)) != CORE_OK
        || (code = core_positive("supply_v", p->supply_v, why)) != CORE_OK)
        return code;
    return core_set(why, CORE_OK, NULL, 0.0, 0.0, 0.0, 0.0);
}

core_code pi_init(pi_controller *c, const pi_params *p, core_problem *why)
{
    core_code code;
    if ((code = pi_check_params(p, why)) != CORE_OK)
        return code;
    c->p = *p;
    pi_reset(c);
    return CORE_OK;
}

void pi_reset(pi_controller *c)
{
    (void)core_set(&c->problem, CORE_OK, NULL, 0.0, 0.0, 0.0, 0.0);
    c->started = 0;
    c->t_last = 0.0;
    c->y_last = 0.0;
    c->e = 0.0;
    c->u_p = c->u_i = 0.0;
    c->u_trk = c->u = 0.0;
    c->n_updates = 0;
    c->n_lost = 0;
}

core_code pi_update(pi_controller *c, double t_s, double y, double r, int y_valid, double *u)
{
    const pi_params *p = &c->p;
    core_code code;
    double y_last, e, u_i;

    if ((code = core_sample(t_s, y, r, y_valid, &c->problem)) != CORE_OK)
        return code;
    y_last = y_valid ? y : c->y_last;
    e = r - y_last;
    u_i = c->u_i;
    if (c->started) {
        const double h = t_s - c->t_last;
        double candidate, u_candidate;
        int pushing_out;
        if (!(h > 0.0))
            return core_set(&c->problem, CORE_NOT_AFTER, NULL, t_s, c->t_last, h, 0.0);
        candidate = c->u_i + p->ki * h * e;
        candidate = pi_clip(candidate, p->supply_v);
        u_candidate = p->kp * e + candidate;
        pushing_out = (u_candidate > p->supply_v && candidate > c->u_i) ||
                      (u_candidate < -p->supply_v && candidate < c->u_i);
        if (!pushing_out)
            u_i = candidate;
    }
    c->y_last = y_last;
    if (!y_valid)
        c->n_lost += 1;
    c->u_i = u_i;
    c->started = 1;
    c->t_last = t_s;
    c->n_updates += 1;
    c->e = e;
    c->u_p = p->kp * e;
    c->u_trk = c->u_p + c->u_i;
    c->u = pi_clip(c->u_trk, p->supply_v);
    if (u != NULL)
        *u = c->u;
    return CORE_OK;
}
