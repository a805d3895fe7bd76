/* controller_driver.c: drive the EMC and PI cores from a text protocol, for
 * tests/test_native_controller_core.py.
 *
 * One command per line on stdin, one line of answer per command on stdout. Numbers are read
 * with strtod (hex floats such as Python's float.hex, or "inf", "nan") and written as hex
 * floats (%a), so that every double round-trips exactly.
 *
 *   emc-default                  -> "params tau_m k_v supply mu_r mu_k0 mu_k1 mu_n0 mu_n1 mu_n2
 *                                    exact dr ts_initial"
 *   pi-default                   -> "params kp ki supply"
 *   emc tau_m k_v supply mu_r mu_k0 mu_k1 mu_n0 mu_n1 mu_n2 exact dr ts_initial omega_m0 y_bar0
 *   pi kp ki supply              -> start that controller (the one later commands act on)
 *   update t y r valid           -> one emc_update / pi_update
 *   reset                        -> emc_reset (with the initial values of "emc") / pi_reset
 *   repr x                       -> x formatted as Python's repr(float)
 *   g4 x                         -> x formatted as Python's format(x, ".4g")
 *
 * Answers to emc / pi / update / reset: "ok\t<state>" or "err\t<message>\t<state>", the
 * message written as the Python models write it (from the core_problem), the state as
 * space-separated key=value pairs.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "emc_core.h"
#include "pi_core.h"

/* ------------------------------------------------------------------ Python's repr(float) */

/* Digits of the p-significant-digit decimal `mantissa` x 10^exp10 written for strtod. */
static double decimal_value(uint64_t mantissa, int exp10)
{
    char buf[64];
    snprintf(buf, sizeof buf, "%llue%d", (unsigned long long)mantissa, exp10);
    return strtod(buf, NULL);
}

/* Shortest decimal digits that read back as x (> 0, finite); among the shortest, the one
 * closest to x (what CPython's repr, David Gay's mode 0, gives). digits gets the digit
 * string without trailing zeros, *point the decimal exponent of the first digit. */
static void shortest_digits(double x, char *digits, int *point)
{
    int p;
    for (p = 1; p <= 17; ++p) {
        char buf[64];
        char *e;
        uint64_t m = 0, best = 0;
        int exp10, i, found = 0;
        double best_dist = 0.0;
        snprintf(buf, sizeof buf, "%.*e", p - 1, x);
        /* buf: d[.ddd]e[+-]xx */
        for (i = 0; buf[i] != 'e'; ++i)
            if (buf[i] != '.')
                m = m * 10u + (uint64_t)(buf[i] - '0');
        e = buf + i + 1;
        exp10 = atoi(e) - (p - 1);
        /* the correctly rounded p digits, then its neighbours (a power of two has a closer
         * neighbour below than above, so the nearest may miss where a neighbour hits) */
        {
            const int64_t offsets[3] = {0, -1, 1};
            int k;
            for (k = 0; k < 3; ++k) {
                uint64_t cand = m + (uint64_t)offsets[k];
                double back, dist;
                if (cand == 0)
                    continue;
                back = decimal_value(cand, exp10);
                if (back != x)
                    continue;
                dist = fabs((double)offsets[k]);
                if (!found || dist < best_dist) {
                    found = 1;
                    best = cand;
                    best_dist = dist;
                }
            }
        }
        if (found) {
            char tmp[32];
            int n;
            snprintf(tmp, sizeof tmp, "%llu", (unsigned long long)best);
            n = (int)strlen(tmp);
            *point = exp10 + n - 1;
            while (n > 1 && tmp[n - 1] == '0')
                tmp[--n] = '\0';
            strcpy(digits, tmp);
            return;
        }
    }
    /* not reached: 17 significant digits always round-trip */
    snprintf(digits, 32, "0");
    *point = 0;
}

static void py_repr(double x, char *out)
{
    char digits[32];
    int point, n, i;
    char *o = out;
    if (isnan(x)) {
        strcpy(out, "nan");
        return;
    }
    if (signbit(x))
        *o++ = '-';
    x = fabs(x);
    if (isinf(x)) {
        strcpy(o, "inf");
        return;
    }
    if (x == 0.0) {
        strcpy(o, "0.0");
        return;
    }
    shortest_digits(x, digits, &point);
    n = (int)strlen(digits);
    if (point < -4 || point >= 16) {
        *o++ = digits[0];
        if (n > 1) {
            *o++ = '.';
            for (i = 1; i < n; ++i)
                *o++ = digits[i];
        }
        sprintf(o, "e%c%02d", point < 0 ? '-' : '+', point < 0 ? -point : point);
    } else if (point < 0) {
        *o++ = '0';
        *o++ = '.';
        for (i = 0; i < -point - 1; ++i)
            *o++ = '0';
        strcpy(o, digits);
    } else if (point + 1 >= n) {
        strcpy(o, digits);
        o += n;
        for (i = 0; i < point + 1 - n; ++i)
            *o++ = '0';
        strcpy(o, ".0");
    } else {
        for (i = 0; i < n; ++i) {
            *o++ = digits[i];
            if (i == point)
                *o++ = '.';
        }
        *o = '\0';
    }
}

/* ------------------------------------------------------------------ messages */

static void format_problem(const core_problem *w, char *out, size_t size)
{
    char a[40], b[40], c[40];
    py_repr(w->value[0], a);
    py_repr(w->value[1], b);
    py_repr(w->value[2], c);
    switch (w->code) {
    case CORE_NOT_FINITE:
        snprintf(out, size, "%s = %s: expected a finite number", w->name, a);
        break;
    case CORE_NOT_POSITIVE:
        snprintf(out, size, "%s = %s: expected a finite value > 0", w->name, a);
        break;
    case CORE_NEGATIVE:
        snprintf(out, size, "%s = %s: expected a finite value >= 0", w->name, a);
        break;
    case CORE_NOT_EIGENVALUE:
        snprintf(out, size, "%s = %s: expected a continuous-time eigenvalue < 0 (rad/s)",
                 w->name, a);
        break;
    case CORE_NOT_COUNT:
        snprintf(out, size, "%s = %s: expected an integer >= 1", w->name, a);
        break;
    case CORE_NOT_AFTER:
        snprintf(out, size,
                 "t = %s: expected a time after the previous update at t = %s"
                 " (elapsed interval %s s must be > 0)", a, b, c);
        break;
    case CORE_DIVERGED:
        if (w->value[3] > 0.0)
            snprintf(out, size,
                     "internal model diverged: omega_m = %s, x_d1 = %s after an interval of"
                     " %s s; forward Euler is unstable for intervals > 2 tau_m = %.4g s: use"
                     " the exact discretisation or a larger design tau_m", a, b, c,
                     w->value[3]);
        else
            snprintf(out, size,
                     "internal model diverged: omega_m = %s, x_d1 = %s after an interval of"
                     " %s s", a, b, c);
        break;
    default:
        snprintf(out, size, "unexpected core code %d", (int)w->code);
        break;
    }
}

/* ------------------------------------------------------------------ state */

static void put(const char *key, double x)
{
    printf(" %s=%a", key, x);
}

static void print_emc(const emc_controller *c)
{
    printf("kind=emc started=%d", (int)c->started);
    put("t_last", c->t_last);
    put("omega_m", c->omega_m);
    put("x_d1", c->x_d1);
    put("x_d2", c->x_d2);
    put("y_bar", c->y_bar);
    put("v", c->v);
    put("r_last", c->r_last);
    put("e_bar", c->e_bar);
    put("e_m", c->e_m);
    put("w_bar0", c->w_bar[0]);
    put("w_bar1", c->w_bar[1]);
    put("w_bar2", c->w_bar[2]);
    put("u", c->u);
    put("u_bar", c->u_bar);
    put("u_trk", c->u_trk);
    put("u_d", c->u_d);
    put("u_unsat", c->u_unsat);
    put("interval_s", c->interval_s);
    printf(" n_updates=%d n_lost=%d saturated=%d", (int)c->n_updates, (int)c->n_lost,
           emc_saturated(c));
}

static void print_pi(const pi_controller *c)
{
    printf("kind=pi started=%d", (int)c->started);
    put("t_last", c->t_last);
    put("y_last", c->y_last);
    put("e", c->e);
    put("u_p", c->u_p);
    put("u_i", c->u_i);
    put("u_trk", c->u_trk);
    put("u", c->u);
    printf(" n_updates=%d n_lost=%d", (int)c->n_updates, (int)c->n_lost);
}

/* ------------------------------------------------------------------ the loop */

enum { NONE, EMC, PI };

typedef struct {
    int kind;
    emc_controller emc;
    double omega_m0, y_bar0;
    pi_controller pi;
} driver;

static void answer(const driver *d, core_code code, const core_problem *why)
{
    if (code == CORE_OK) {
        printf("ok\t");
    } else {
        char msg[512];
        format_problem(why, msg, sizeof msg);
        printf("err\t%s\t", msg);
    }
    if (d->kind == EMC)
        print_emc(&d->emc);
    else if (d->kind == PI)
        print_pi(&d->pi);
    else
        printf("kind=none");
    printf("\n");
}

static int numbers(char *rest, double *x, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        char *end;
        x[i] = strtod(rest, &end);
        if (end == rest)
            return 0;
        rest = end;
    }
    return 1;
}

static void command(driver *d, char *line)
{
    char *rest = line;
    double x[14];
    core_problem why;
    while (*rest != '\0' && *rest != ' ')
        ++rest;
    if (*rest == ' ')
        *rest++ = '\0';

    if (strcmp(line, "emc-default") == 0) {
        emc_params p;
        emc_default_params(&p);
        printf("params %a %a %a %a %a %a %a %a %a %d %d %a\n", p.tau_m_s, p.k_v, p.supply_v,
               p.mu_r, p.mu_k[0], p.mu_k[1], p.mu_n[0], p.mu_n[1], p.mu_n[2], (int)p.exact,
               (int)p.disturbance_rejection, p.ts_initial_s);
    } else if (strcmp(line, "pi-default") == 0) {
        pi_params p;
        pi_default_params(&p);
        printf("params %a %a %a\n", p.kp, p.ki, p.supply_v);
    } else if (strcmp(line, "emc") == 0 && numbers(rest, x, 14)) {
        emc_params p;
        core_code code;
        p.tau_m_s = x[0];
        p.k_v = x[1];
        p.supply_v = x[2];
        p.mu_r = x[3];
        p.mu_k[0] = x[4];
        p.mu_k[1] = x[5];
        p.mu_n[0] = x[6];
        p.mu_n[1] = x[7];
        p.mu_n[2] = x[8];
        p.exact = (int32_t)x[9];
        p.disturbance_rejection = (int32_t)x[10];
        p.ts_initial_s = x[11];
        code = emc_init(&d->emc, &p, x[12], x[13], &why);
        if (code == CORE_OK) {
            d->kind = EMC;
            d->omega_m0 = x[12];
            d->y_bar0 = x[13];
        }
        answer(d, code, &why);
    } else if (strcmp(line, "pi") == 0 && numbers(rest, x, 3)) {
        pi_params p;
        core_code code;
        p.kp = x[0];
        p.ki = x[1];
        p.supply_v = x[2];
        code = pi_init(&d->pi, &p, &why);
        if (code == CORE_OK)
            d->kind = PI;
        answer(d, code, &why);
    } else if (strcmp(line, "update") == 0 && d->kind != NONE && numbers(rest, x, 4)) {
        double u = -1.0;   /* left alone on failure, the command otherwise */
        double want;
        core_code code;
        if (d->kind == EMC) {
            code = emc_update(&d->emc, x[0], x[1], x[2], x[3] != 0.0, &u);
            why = d->emc.problem;
            want = code == CORE_OK ? d->emc.u : -1.0;
        } else {
            code = pi_update(&d->pi, x[0], x[1], x[2], x[3] != 0.0, &u);
            why = d->pi.problem;
            want = code == CORE_OK ? d->pi.u : -1.0;
        }
        if (!(u == want || (isnan(u) && isnan(want))))
            printf("bad-u ");
        answer(d, code, &why);
    } else if (strcmp(line, "reset") == 0 && d->kind != NONE) {
        if (d->kind == EMC)
            emc_reset(&d->emc, d->omega_m0, d->y_bar0);
        else
            pi_reset(&d->pi);
        answer(d, CORE_OK, NULL);
    } else if (strcmp(line, "repr") == 0 && numbers(rest, x, 1)) {
        char buf[40];
        py_repr(x[0], buf);
        printf("%s\n", buf);
    } else if (strcmp(line, "g4") == 0 && numbers(rest, x, 1)) {
        printf("%.4g\n", x[0]);
    } else {
        printf("bad command\n");
    }
}

int main(void)
{
    static driver d;
    char line[1024];
    d.kind = NONE;
    while (fgets(line, sizeof line, stdin) != NULL) {
        size_t n = strlen(line);
        while (n > 0 && (line[n - 1] == '\n' || line[n - 1] == '\r'))
            line[--n] = '\0';
        if (n == 0)
            continue;
        command(&d, line);
    }
    return 0;
}
