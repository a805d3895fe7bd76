/* motor_core.c: the DC motor of emc_fmu/motor.py, operation for operation.
 *
 * Every expression below is the Python one with the same floating-point operations in the same
 * order (Python evaluates a * b / c as (a * b) / c, x ** 2 calls libm pow(x, 2.0), max(a, b)
 * keeps a unless b > a), so that on the same libm both give the same bits. Comments name the
 * Python function each C function ports.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "core_checks.h"
#include "motor_core.h"

/* math.pi and TWO_PI = 2.0 * math.pi (exact doubling). */
static const double PY_PI = 0x1.921fb54442d18p+1;
static const double TWO_PI = 2.0 * 0x1.921fb54442d18p+1;

#define MOTOR_MAX_ROOTS 100000L     /* _LinearFlow.speed_extrema: len(roots) < 100000 */
#define MOTOR_BISECTIONS 200        /* _first_zero: range(200) */

/* Names of the parameters, in the order MotorParams.__post_init__ checks them. */
enum { P_TAU_M, P_TAU_A, P_K_V, P_INERTIA, P_SUPPLY_V, P_COULOMB, P_NOISE, P_COUNTS, P_NAMES };
static const char *const MOTOR_NAMES[P_NAMES] = {
    "tau_m", "tau_a", "k_v", "inertia", "supply_v", "coulomb_friction", "noise_std",
    "counts_per_rev"
};

/* Python's x ** 2 for a float: CPython's float_pow calls libm pow(|x|, 2.0). The exponent goes
 * through a volatile so that the compiler cannot fold the call into x * x (glibc's pow and the
 * correctly rounded product differ in the last bit for about 1 argument in 1000). */
static double py_square(double x)
{
    volatile double two = 2.0;
    return pow(fabs(x), two);
}

static core_code motor_check_params_named(const motor_params *p,
                                          const char *const names[P_NAMES], core_problem *why)
{
    core_code rc;
    if ((rc = core_positive(names[P_TAU_M], p->tau_m_s, why)) != CORE_OK
        || (rc = core_positive(names[P_TAU_A], p->tau_a_s, why)) != CORE_OK
        || (rc = core_positive(names[P_K_V], p->k_v, why)) != CORE_OK
        || (rc = core_positive(names[P_INERTIA], p->inertia_kgm2, why)) != CORE_OK
        || (rc = core_positive(names[P_SUPPLY_V], p->supply_v, why)) != CORE_OK
        || (rc = core_non_negative(names[P_COULOMB], p->coulomb_nm, why)) != CORE_OK
        || (rc = core_non_negative(names[P_NOISE], p->noise_std_rad_s, why)) != CORE_OK) {
        return rc;
    }
    if (p->counts_per_rev < 1) {
        core_set(why, CORE_NOT_COUNT, names[P_COUNTS], (double)p->counts_per_rev, 0.0, 0.0,
                    0.0);
        return CORE_NOT_COUNT;
    }
    return CORE_OK;
}

core_code motor_check_params(const motor_params *p, core_problem *why)
{
    return motor_check_params_named(p, MOTOR_NAMES, why);
}

void motor_default_params(motor_params *p)
{
    /* emc_fmu/constants.py: TAU_M_S, TAU_A_S, K_V (solved from the paper's Eq. (4)),
     * INERTIA_KGM2, SUPPLY_V, ENCODER_COUNTS_PER_REV; MotorParams: no friction, no noise,
     * seed 0 */
    p->tau_m_s = 0x1.2758beac6ef30p-5;      /* 0.036053059014618305 */
    p->tau_a_s = 0x1.48cfd1f7221b3p-9;      /* 0.002508634930169695 */
    p->k_v = 0x1.681da2cd807cbp+0;          /* 1.4067022086824064 */
    p->inertia_kgm2 = 0.01;
    p->supply_v = 12.0;
    p->coulomb_nm = 0.0;
    p->counts_per_rev = 720;
    p->noise_std_rad_s = 0.0;
    p->seed = 0;
}

/* MotorParams.resistance_ohm: tau_m * k_v ** 2 / J */
double motor_resistance(const motor_params *p)
{
    return p->tau_m_s * py_square(p->k_v) / p->inertia_kgm2;
}

/* MotorParams.inductance_h: tau_a * R */
double motor_inductance(const motor_params *p)
{
    return p->tau_a_s * motor_resistance(p);
}

/* ------------------------------------------------------------------ _LinearFlow */

static void flow_init(motor *m)
{
    const motor_params *p = &m->p;
    m->r_ohm = motor_resistance(p);
    m->a12 = p->k_v / p->inertia_kgm2;
    m->a21 = -p->k_v / motor_inductance(p);
    m->a22 = -m->r_ohm / motor_inductance(p);
    m->sigma = 0.5 * m->a22;
    m->det = -m->a12 * m->a21;
    m->delta2 = py_square(m->sigma) - m->det;
    m->delta = sqrt(fabs(m->delta2));
}

/* _LinearFlow.e01 */
static void flow_e01(const motor *m, double t, double *e0, double *e1)
{
    double s = m->sigma, dl = m->delta;
    double es;
    if (m->delta2 > 0.0) {
        double ep = exp((s + dl) * t), em = exp((s - dl) * t);
        double x = 2.0 * dl * t;
        *e1 = x < 1.0 ? em * expm1(x) / (2.0 * dl) : (ep - em) / (2.0 * dl);
        *e0 = 0.5 * (ep + em);
        return;
    }
    es = exp(s * t);
    if (m->delta2 < 0.0) {
        *e0 = es * cos(dl * t);
        *e1 = es * sin(dl * t) / dl;
        return;
    }
    *e0 = es;
    *e1 = t * es;
}

/* _LinearFlow.equilibrium */
static void flow_equilibrium(const motor *m, double v, double tq, double *w_eq, double *i_eq)
{
    *i_eq = tq / m->p.k_v;
    *w_eq = (v - m->r_ohm * *i_eq) / m->p.k_v;
}

/* _LinearFlow.flow: (omega, i, dtheta) after t seconds */
static void flow_flow(const motor *m, double t, double omega, double current, double v,
                      double tq, double *omega_out, double *current_out, double *dtheta)
{
    double w_eq, i_eq, d0, d1, e0, e1, m0, m1, f0, f1;
    flow_equilibrium(m, v, tq, &w_eq, &i_eq);
    d0 = omega - w_eq;
    d1 = current - i_eq;
    flow_e01(m, t, &e0, &e1);
    m0 = -m->sigma * d0 + m->a12 * d1;
    m1 = m->a21 * d0 + (m->a22 - m->sigma) * d1;
    f0 = (e0 - 1.0) * d0 + e1 * m0;
    f1 = (e0 - 1.0) * d1 + e1 * m1;
    *dtheta = w_eq * t + (m->a22 * f0 - m->a12 * f1) / m->det;
    *omega_out = w_eq + d0 + f0;
    *current_out = i_eq + d1 + f1;
}

/* _LinearFlow.speed */
static double flow_speed(const motor *m, double t, double omega, double current, double v,
                         double tq)
{
    double w_eq, i_eq, d0, d1, e0, e1;
    flow_equilibrium(m, v, tq, &w_eq, &i_eq);
    d0 = omega - w_eq;
    d1 = current - i_eq;
    flow_e01(m, t, &e0, &e1);
    return w_eq + e0 * d0 + e1 * (-m->sigma * d0 + m->a12 * d1);
}

/* _LinearFlow.speed_extrema, as a generator: the Python list is produced in increasing order
 * and then filtered by 0 < r < horizon; here each root is produced, filtered and handed out
 * when asked for, so that no array of up to 100000 roots is needed. */
typedef struct {
    int oscillating;        /* delta2 < 0: the roots (x + k pi) / nu */
    int pending;            /* the single root of the other cases, not yet handed out */
    double single;
    double x, nu, horizon;
    long count;             /* len(roots) */
} extrema_iter;

static void extrema_start(extrema_iter *it, const motor *m, double horizon, double omega,
                          double current, double v, double tq)
{
    double w_eq, i_eq, d0, d1, g0, g1, p, q;
    flow_equilibrium(m, v, tq, &w_eq, &i_eq);
    d0 = omega - w_eq;
    d1 = current - i_eq;
    g0 = m->a12 * d1;
    g1 = m->a21 * d0 + m->a22 * d1;
    p = g0;
    q = -m->sigma * g0 + m->a12 * g1;
    it->oscillating = 0;
    it->pending = 0;
    it->single = 0.0;
    it->x = 0.0;
    it->nu = 0.0;
    it->horizon = horizon;
    it->count = 0;
    if (m->delta2 > 0.0) {
        double alpha = p + q / m->delta, beta = p - q / m->delta;
        if (alpha != 0.0 && -beta / alpha > 1.0) {
            it->single = log(-beta / alpha) / (2.0 * m->delta);
            it->pending = 1;
        }
    } else if (m->delta2 < 0.0) {
        double r;
        it->oscillating = 1;
        it->nu = m->delta;
        /* Python's float %: fmod, then the divisor's sign (CPython float_rem) */
        r = fmod(atan2(q / it->nu, p) + 0.5 * PY_PI, PY_PI);
        if (r != 0.0) {
            if ((PY_PI < 0.0) != (r < 0.0)) {
                r += PY_PI;
            }
        } else {
            r = copysign(0.0, PY_PI);
        }
        it->x = r;
    } else if (q != 0.0 && -p / q > 0.0) {
        it->single = -p / q;
        it->pending = 1;
    }
}

/* The next root kept by the filter 0 < r < horizon: 1 and *r, or 0 when there is none. */
static int extrema_next(extrema_iter *it, double *r)
{
    if (it->oscillating) {
        while (it->x / it->nu < it->horizon && it->count < MOTOR_MAX_ROOTS) {
            int have = 0;
            double root = 0.0;
            if (it->x > 0.0) {
                root = it->x / it->nu;
                it->count++;
                have = 1;
            }
            it->x += PY_PI;
            if (have && 0.0 < root && root < it->horizon) {
                *r = root;
                return 1;
            }
        }
        return 0;
    }
    if (it->pending) {
        it->pending = 0;
        if (0.0 < it->single && it->single < it->horizon) {
            *r = it->single;
            return 1;
        }
    }
    return 0;
}

/* ------------------------------------------------------------------ Encoder */

/* math.floor(theta / step) as an integer. Python's integers are unbounded; here the count
 * saturates at the int64 range (reached only beyond |theta| ~ 1e19 step angles) and a NaN
 * angle (Python: ValueError) counts 0. */
static int64_t encoder_count(double step_rad, double theta)
{
    double f = floor(theta / step_rad);
    if (f != f) {
        return 0;
    }
    if (f >= 9223372036854775807.0) {
        return INT64_MAX;
    }
    if (f <= -9223372036854775808.0) {
        return INT64_MIN;
    }
    return (int64_t)f;
}

/* float(n - counts_last), exact integer difference first as Python does (both counts are far
 * inside the int64 range in any real use; the saturated extremes fall back to doubles). */
static double count_difference(int64_t n, int64_t last)
{
    if ((last < 0 && n > INT64_MAX + last) || (last > 0 && n < INT64_MIN + last)) {
        return (double)n - (double)last;
    }
    return (double)(n - last);
}

/* Encoder.sample */
static void encoder_sample(motor *m)
{
    int64_t n = encoder_count(m->step_rad, m->theta);
    if (m->elapsed_s > 0.0) {
        m->omega_meas = count_difference(n, m->counts_last) * m->step_rad / m->elapsed_s;
        if (m->p.noise_std_rad_s > 0.0) {
            m->omega_meas += py_random_gauss(&m->rng, 0.0, m->p.noise_std_rad_s);
        }
    }
    m->counts_last = n;
    m->elapsed_s = 0.0;
}

int64_t motor_counts(const motor *m)
{
    return encoder_count(m->step_rad, m->theta);
}

/* ------------------------------------------------------------------ DCMotor */

core_code motor_init(motor *m, const motor_params *p, double omega0, double theta0,
                     core_problem *why)
{
    core_code rc;
    if ((rc = motor_check_params(p, why)) != CORE_OK
        || (rc = core_finite("omega0", omega0, why)) != CORE_OK
        || (rc = core_finite("theta0", theta0, why)) != CORE_OK) {
        return rc;
    }
    m->p = *p;
    core_set(&m->problem, CORE_OK, NULL, 0.0, 0.0, 0.0, 0.0);
    flow_init(m);
    m->omega0 = omega0;
    m->theta0 = theta0;
    motor_reset(m);
    return CORE_OK;
}

/* DCMotor.reset (a new Encoder: step, reseeded generator, counts armed at the angle) */
void motor_reset(motor *m)
{
    m->omega = m->omega0;
    m->current = 0.0;
    m->theta = m->theta0;
    m->voltage = 0.0;
    m->time_s = 0.0;
    m->step_rad = TWO_PI / (double)m->p.counts_per_rev;
    py_random_seed(&m->rng, (int64_t)m->p.seed);
    m->counts_last = encoder_count(m->step_rad, m->theta);
    m->elapsed_s = 0.0;
    m->omega_meas = 0.0;
}

/* DCMotor._advance */
static void motor_advance(motor *m, double t, double v, double tq)
{
    double dtheta;
    flow_flow(m, t, m->omega, m->current, v, tq, &m->omega, &m->current, &dtheta);
    m->theta += dtheta;
}

/* DCMotor._stuck: 1 and *t_break when break-away comes before `remaining` (state advanced to
 * it), else 0 (state advanced by `remaining`). */
static int motor_stuck(motor *m, double remaining, double v, double t_load, double *t_break_out)
{
    const motor_params *p = &m->p;
    double tau_a = p->tau_a_s;
    double i_inf = v / motor_resistance(p);
    double i0 = m->current;
    double net_inf = p->k_v * i_inf - t_load;
    double t_break = 0.0, dt;
    int have_break = 0;
    if (fabs(net_inf) > p->coulomb_nm && i0 != i_inf) {
        double target = (t_load + copysign(p->coulomb_nm, net_inf)) / p->k_v;
        double ratio = (target - i_inf) / (i0 - i_inf);
        if (0.0 < ratio && ratio <= 1.0) {
            t_break = -tau_a * log(ratio);
            have_break = 1;
        }
    }
    dt = (!have_break || t_break >= remaining) ? remaining : t_break;
    m->current = i_inf + (i0 - i_inf) * exp(-dt / tau_a);
    if (dt == remaining) {
        return 0;
    }
    *t_break_out = dt;
    return 1;
}

/* DCMotor._first_zero: 1 and *t_zero (first time in (0, horizon] where sign * omega falls to
 * 0 under torque tq), or 0. */
static int motor_first_zero(const motor *m, double horizon, double v, double tq, int sign,
                            double *t_zero)
{
    double w = m->omega, i = m->current, s = (double)sign;
    double lo = 0.0, hi;
    int last = 0;
    extrema_iter it;
    extrema_start(&it, m, horizon, w, i, v, tq);
    while (!last) {
        if (!extrema_next(&it, &hi)) {     /* ends = roots + [horizon] */
            hi = horizon;
            last = 1;
        }
        if (s * flow_speed(m, hi, w, i, v, tq) <= 0.0) {
            int k;
            for (k = 0; k < MOTOR_BISECTIONS; k++) {
                double mid = 0.5 * (lo + hi);
                if (mid <= lo || mid >= hi) {
                    break;
                }
                if (s * flow_speed(m, mid, w, i, v, tq) <= 0.0) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            *t_zero = hi;
            return 1;
        }
        lo = hi;
    }
    return 0;
}

/* DCMotor._advance_with_friction */
static core_code motor_advance_with_friction(motor *m, double h, double v, double t_load)
{
    double tc = m->p.coulomb_nm, k_v = m->p.k_v;
    double remaining = h;
    int forced_sign = 0;
    int seg;
    for (seg = 0; seg < MOTOR_MAX_SEGMENTS; seg++) {
        int sign;
        double tq, t_zero;
        if (remaining <= 0.0) {
            return CORE_OK;
        }
        if (m->omega == 0.0 && forced_sign == 0) {
            double net = k_v * m->current - t_load;
            if (fabs(net) <= tc) {
                double t_break;
                if (!motor_stuck(m, remaining, v, t_load, &t_break)) {
                    return CORE_OK;
                }
                remaining -= t_break;
                forced_sign = k_v * m->current - t_load > 0.0 ? 1 : -1;
                continue;
            }
            forced_sign = net > 0.0 ? 1 : -1;
        }
        sign = forced_sign != 0 ? forced_sign : (m->omega > 0.0 ? 1 : -1);
        forced_sign = 0;
        tq = t_load + (double)sign * tc;
        if (!motor_first_zero(m, remaining, v, tq, sign, &t_zero)) {
            motor_advance(m, remaining, v, tq);
            return CORE_OK;
        }
        motor_advance(m, t_zero, v, tq);
        m->omega = 0.0;
        remaining -= t_zero;
    }
    core_set(&m->problem, CORE_TOO_MANY_EVENTS, NULL, (double)MOTOR_MAX_SEGMENTS, h,
                m->time_s, 0.0);
    return CORE_TOO_MANY_EVENTS;
}

/* DCMotor.step */
core_code motor_step(motor *m, double h, double voltage, double load_torque, int sample)
{
    core_code rc;
    double limit, v;
    if ((rc = core_positive("h", h, &m->problem)) != CORE_OK
        || (rc = core_finite("V", voltage, &m->problem)) != CORE_OK
        || (rc = core_finite("load_torque", load_torque, &m->problem)) != CORE_OK) {
        return rc;
    }
    limit = m->p.supply_v;
    /* min(max(v, -limit), limit) */
    v = voltage;
    if (-limit > v) {
        v = -limit;
    }
    if (limit < v) {
        v = limit;
    }
    m->voltage = v;
    if (m->p.coulomb_nm > 0.0) {
        if ((rc = motor_advance_with_friction(m, h, v, load_torque)) != CORE_OK) {
            return rc;
        }
    } else {
        motor_advance(m, h, v, load_torque);
    }
    m->time_s += h;
    m->elapsed_s += h;
    if (sample) {
        encoder_sample(m);
    }
    return CORE_OK;
}
