/* emc_core.c: Embedded Model Control of one DC motor (see emc_core.h).
 *
 * A port of emc_fmu/emc.py and emc_fmu/discretize.py, expression for expression: every sum,
 * product and quotient is written with the operands in the order and association Python
 * evaluates them ("a * b / c" is (a * b) / c, "a + b + c" is (a + b) + c), exp and expm1 come
 * from <math.h> as math.exp and math.expm1 come from the C library, and min/max follow the
 * semantics of Python's builtins (max(a, b) is b only when b > a). Built with floating-point
 * contraction off (no fused multiply-add: -ffp-contract=off, the default of GCC in an ISO C
 * mode), the numbers are those of the Python models, bit for bit.
 *
 * C99; no heap, no I/O, no global mutable state.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "core_checks.h"
#include "core_problem.h"
#include "emc_core.h"

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

/* ------------------------------------------------------------------ problems and checks */

/* ------------------------------------------------------------------ defaults */

void emc_default_params(emc_params *p)
{
    /* constants.motor_constants_from_tf(PAPER_BETA0, PAPER_ALPHA0, PAPER_ALPHA1,
     * PAPER_TF_SAMPLE_S), operation for operation. */
    const double beta0 = 0.1313, alpha0 = -0.1471, alpha1 = -0.4835, t_s = 0.01;
    const double d = 2.0 * t_s * t_s / (1.0 + alpha1 + alpha0);
    const double tm_ta = (t_s * t_s - alpha1 * d) / 4.0;
    const double tau_m = (d - 2.0 * tm_ta) / t_s;

    p->tau_m_s = tau_m;
    p->k_v = t_s * t_s / (beta0 * d);
    p->supply_v = 12.0;
    p->mu_r = -2.5647;
    p->mu_k[0] = -2.5647;
    p->mu_k[1] = -2.5647;
    p->mu_n[0] = -14.3842;
    p->mu_n[1] = -14.3842;
    p->mu_n[2] = -14.3839;
    p->exact = 0;
    p->disturbance_rejection = 1;
    p->ts_initial_s = 0.02;
}

core_code emc_check_params(const emc_params *p, core_problem *why)
{
    static const char *const mu_k_names[2] = {"mu_K[0]", "mu_K[1]"};
    static const char *const mu_n_names[3] = {"mu_N[0]", "mu_N[1]", "mu_N[2]"};
    core_code code;
    int i;

    if ((code = core_positive("tau_m", p->tau_m_s, why)) != CORE_OK)
        return code;
    if ((code = core_positive("k_v", p->k_v, why)) != CORE_OK)
        return code;
    if ((code = core_positive("supply_v", p->supply_v, why)) != CORE_OK)
        return code;
    if ((code = core_negative("mu_R", p->mu_r, why)) != CORE_OK)
        return code;
    for (i = 0; i < 2; ++i)
        if ((code = core_negative(mu_k_names[i], p->mu_k[i], why)) != CORE_OK)
            return code;
    for (i = 0; i < 3; ++i)
        if ((code = core_negative(mu_n_names[i], p->mu_n[i], why)) != CORE_OK)
            return code;
    /* discretization: any exact != 0 is the exact one; no string to check */
    if ((code = core_positive("ts_initial", p->ts_initial_s, why)) != CORE_OK)
        return code;
    core_set(why, CORE_OK, NULL, 0.0, 0.0, 0.0, 0.0);
    return CORE_OK;
}

/* ------------------------------------------------------------------ discretisation */

typedef struct {
    double ts, a, b, h1, h2;    /* discretize.InternalModel */
} emc_model;

typedef struct {
    emc_model model;
    double k1, k2, k3;          /* observer gain K = G L */
    double k_r, n_r;            /* reference gains */
    double k_p, k_i;            /* tracking PI */
    double m1, m2;              /* disturbance gain M */
} emc_gains;

/* discretize.exp_neg_minus_one_plus: exp(-x) - 1 + x */
static double exp_neg_minus_one_plus(double x)
{
    if (x < 0.05) {
        double term = x * x / 2.0, total = 0.0;
        int n;
        for (n = 3; n < 14; ++n) {
            total += term;
            term *= -x / (double)n;
        }
        return total;
    }
    return expm1(-x) + x;
}

/* discretize.internal_model (ts > 0 finite, tau and k_v already checked) */
static emc_model internal_model(double ts, double tau, double k_v, int exact)
{
    emc_model m;
    m.ts = ts;
    if (!exact) {
        m.a = 1.0 - ts / tau;
        m.b = ts / (tau * k_v);
        m.h1 = ts;
        m.h2 = 0.0;
    } else {
        const double x = ts / tau;
        const double one_minus_a = -expm1(-x);      /* one_minus_exp_neg(x) */
        m.a = exp(-x);
        m.b = one_minus_a / k_v;
        m.h1 = tau * one_minus_a;
        m.h2 = tau * tau * exp_neg_minus_one_plus(x);
    }
    return m;
}

/* EMCController.gains */
static emc_gains emc_gains_for(const emc_params *p, double ts)
{
    emc_gains g;
    const emc_model *m = &g.model;
    double r1, r2, r3, s1, s2, s3, rho, lam;

    g.model = internal_model(ts, p->tau_m_s, p->k_v, p->exact != 0);

    /* reference_gains */
    rho = expm1(p->mu_r * m->ts);
    lam = 1.0 + rho;
    g.k_r = (m->a - lam) / m->b;
    g.n_r = -rho / m->b;

    /* tracking_pi_gains */
    r1 = expm1(p->mu_k[0] * m->ts);
    r2 = expm1(p->mu_k[1] * m->ts);
    g.k_p = (m->a - 1.0 - r1 - r2) / m->b;
    g.k_i = r1 * r2 / m->b;

    /* observer_gain */
    r1 = expm1(p->mu_n[0] * m->ts);
    r2 = expm1(p->mu_n[1] * m->ts);
    r3 = expm1(p->mu_n[2] * m->ts);
    s1 = r1 + r2 + r3;
    s2 = r1 * r2 + r1 * r3 + r2 * r3;
    s3 = r1 * r2 * r3;
    g.k1 = m->a - 1.0 - s1;
    g.k3 = -s3 / (m->h1 * m->ts);
    g.k2 = (s2 - g.k3 * m->h2) / m->h1;

    /* disturbance_gain */
    g.m1 = m->h1 / m->b;
    g.m2 = m->h2 / m->b;
    return g;
}

/* ------------------------------------------------------------------ controller */

core_code emc_init(emc_controller *c, const emc_params *p, double omega_m0, double y_bar0,
                   core_problem *why)
{
    core_code code;
    if ((code = emc_check_params(p, why)) != CORE_OK)
        return code;
    if ((code = core_finite("omega_m0", omega_m0, why)) != CORE_OK)
        return code;
    if ((code = core_finite("y_bar0", y_bar0, why)) != CORE_OK)
        return code;
    c->p = *p;
    emc_reset(c, omega_m0, y_bar0);
    core_set(why, CORE_OK, NULL, 0.0, 0.0, 0.0, 0.0);
    return CORE_OK;
}

void emc_reset(emc_controller *c, double omega_m0, double y_bar0)
{
    core_set(&c->problem, CORE_OK, NULL, 0.0, 0.0, 0.0, 0.0);
    c->started = 0;
    c->t_last = 0.0;
    c->omega_m = omega_m0;
    c->x_d1 = 0.0;
    c->x_d2 = 0.0;
    c->y_bar = y_bar0;
    c->v = 0.0;
    c->r_last = 0.0;
    c->e_bar = 0.0;
    c->e_m = 0.0;
    c->w_bar[0] = c->w_bar[1] = c->w_bar[2] = 0.0;
    c->u = c->u_bar = c->u_trk = c->u_d = 0.0;
    c->u_unsat = 0.0;
    c->interval_s = c->p.ts_initial_s;
    c->n_updates = 0;
    c->n_lost = 0;
}

int emc_saturated(const emc_controller *c)
{
    if (c->u_unsat > c->p.supply_v)
        return 1;
    if (c->u_unsat < -c->p.supply_v)
        return -1;
    return 0;
}

/* The propagated state of EMCController._propagate, before it is committed. */
typedef struct {
    double omega_m, x_d1, x_d2, y_bar, v;
} emc_next;

/* EMCController._propagate: CORE_OK and *n, or CORE_DIVERGED in c->problem (c unchanged
 * otherwise). */
static core_code emc_propagate(emc_controller *c, const emc_gains *g, emc_next *n)
{
    const emc_model *m = &g->model;
    const double e = c->e_m;
    const double w = c->omega_m, d1 = c->x_d1, d2 = c->x_d2;
    const double omega_m = m->a * w + m->h1 * d1 + m->h2 * d2 + m->b * c->u + g->k1 * e;
    const double x_d1 = d1 + m->ts * d2 + g->k2 * e;
    const double x_d2 = d2 + g->k3 * e;
    const double increment = g->k_i * c->e_bar;
    const double v = c->v + increment;
    double lam;
    int sat, winding;

    if (!(isfinite(omega_m) && isfinite(x_d1) && isfinite(x_d2) && isfinite(v))) {
        const double two_tau = 2.0 * c->p.tau_m_s;
        const double hint = (!c->p.exact && m->ts > two_tau) ? two_tau : 0.0;
        return core_set(&c->problem, CORE_DIVERGED, NULL, omega_m, x_d1, m->ts, hint);
    }
    n->omega_m = omega_m;
    n->x_d1 = x_d1;
    n->x_d2 = x_d2;
    lam = 1.0 + expm1(c->p.mu_r * m->ts);
    n->y_bar = lam * c->y_bar + (1.0 - lam) * c->r_last;
    sat = emc_saturated(c);
    winding = (sat > 0 && increment > 0.0) || (sat < 0 && increment < 0.0);
    n->v = winding ? c->v : v;
    return CORE_OK;
}

core_code emc_update(emc_controller *c, double t_s, double y, double r, int y_valid, double *u)
{
    const emc_params *p = &c->p;
    emc_gains g;
    core_code code;
    double e_m, x;

    if ((code = core_sample(t_s, y, r, y_valid, &c->problem)) != CORE_OK)
        return code;

    if (!c->started) {
        g = emc_gains_for(p, p->ts_initial_s);
    } else {
        emc_next n;
        const double h = t_s - c->t_last;
        if (!(h > 0.0))
            return core_set(&c->problem, CORE_NOT_AFTER, NULL, t_s, c->t_last, h, 0.0);
        /* internal_model's require_interval("Ts", h): only an overflowed difference fails */
        if ((code = core_positive("Ts", h, &c->problem)) != CORE_OK)
            return code;
        g = emc_gains_for(p, h);
        if ((code = emc_propagate(c, &g, &n)) != CORE_OK)
            return code;
        c->omega_m = n.omega_m;
        c->x_d1 = n.x_d1;
        c->x_d2 = n.x_d2;
        c->y_bar = n.y_bar;
        c->v = n.v;
    }
    c->started = 1;
    c->t_last = t_s;
    c->interval_s = g.model.ts;
    c->n_updates += 1;

    if (y_valid) {
        e_m = y - c->omega_m;
    } else {
        e_m = 0.0;
        c->n_lost += 1;
    }
    c->e_m = e_m;
    c->w_bar[0] = g.k1 * e_m / g.model.ts;
    c->w_bar[1] = g.k2 * e_m / g.model.ts;
    c->w_bar[2] = g.k3 * e_m / g.model.ts;
    c->r_last = r;

    c->e_bar = c->y_bar - c->omega_m;
    c->u_bar = -g.k_r * c->y_bar + g.n_r * r;
    c->u_trk = g.k_p * c->e_bar + c->v;
    c->u_d = p->disturbance_rejection ? (g.m1 * c->x_d1 + g.m2 * c->x_d2) : 0.0;
    c->u_unsat = c->u_bar + c->u_trk - c->u_d;
    /* min(max(u_unsat, -supply), supply) with Python's semantics (NaN passes through) */
    x = c->u_unsat;
    if (-p->supply_v > x)
        x = -p->supply_v;
    if (p->supply_v < x)
        x = p->supply_v;
    c->u = x;
    if (u != NULL)
        *u = c->u;
    return CORE_OK;
}
