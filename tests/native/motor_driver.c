/* motor_driver.c: a text front end to the motor, robot and pyrandom cores for the tests
 * (tests/test_native_motor_core.py).
 *
 * One command per line on stdin, one answer line per command on stdout. Numbers in: anything
 * strtod reads (the tests send float.hex()); numbers out: "%a" (read back with float.fromhex),
 * so that doubles round-trip exactly. Integers in decimal.
 *
 *   motor <tau_m> <tau_a> <k_v> <J> <supply_v> <coulomb> <counts> <noise> <seed> <omega0> <theta0>
 *   mstep <h> <V> <load> <sample>              mreset              mstate
 *   robot <r> <track> <substep> <left: 9 motor params> <right: 9> <x0> <y0> <theta0>
 *   rstep <h> <V_left> <V_right> <load_left> <load_right> <sample>   rreset   rstate
 *   mdefaults | rdefaults                      the default parameters
 *   seed <n> | random | gauss <mu> <sigma> | state     the generator alone
 *   repr <x>                                   the driver's Python-repr float formatter
 *
 * Answers: "ok <fields>" or "err <code> <name|-> <v0> <v1> <v2> <v3> <fields>\t<message>", the
 * message written as the Python models write it (Python repr for the floats).
 *   motor fields: M omega omega_meas theta current voltage time_s counts counts_last elapsed_s
 *                 step_rad has_gauss_next gauss_next r_ohm a12 a21 a22 sigma det delta2 delta
 *   robot fields: R x y theta time_s v yaw_rate, then the left and the right motor's fields.
 */
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "motor_core.h"
#include "pyrandom.h"
#include "robot_core.h"

/* ------------------------------------------------------------ Python repr of a float */

/* Digits of the shortest decimal that reads back as x (and the nearest such if several), as
 * CPython's repr (David Gay's dtoa mode 0): digits[] without a point, *exp10 the decimal
 * exponent of the first digit. x finite and non-zero, positive. */
static void shortest_digits(double x, char *digits, int *exp10)
{
    char buf[64];
    int prec;
    for (prec = 1; prec <= 17; prec++) {
        /* the correctly rounded prec-digit decimal, and its neighbours one unit away (at a
         * power of two the rounding interval is lopsided, so the nearest may miss while a
         * neighbour reads back) */
        unsigned long long mant = 0, best_mant = 0;
        int e, k, found = 0;
        double best_dist = 0.0;
        char *p;
        snprintf(buf, sizeof buf, "%.*e", prec - 1, x);
        for (p = buf; *p != 'e'; p++) {
            if (*p >= '0' && *p <= '9') {
                mant = mant * 10 + (unsigned long long)(*p - '0');
            }
        }
        e = atoi(p + 1) - (prec - 1);      /* value = mant * 10^e */
        for (k = 0; k < 3; k++) {
            unsigned long long cand = k == 0 ? mant : k == 1 ? mant - 1 : mant + 1;
            double back, dist;
            snprintf(buf, sizeof buf, "%llue%d", cand, e);
            back = strtod(buf, NULL);
            if (back != x) {
                continue;
            }
            {
                /* closeness to x, in long double to tell neighbours apart */
                long double v = strtold(buf, NULL);
                dist = (double)fabsl(v - (long double)x);
            }
            if (!found || dist < best_dist) {
                found = 1;
                best_dist = dist;
                best_mant = cand;
            }
        }
        if (found) {
            int n;
            snprintf(buf, sizeof buf, "%llu", best_mant);
            n = (int)strlen(buf);
            *exp10 = e + n - 1;
            while (n > 1 && buf[n - 1] == '0') {
                buf[--n] = '\0';
            }
            strcpy(digits, buf);
            return;
        }
    }
    /* not reached: 17 digits always read back */
    snprintf(buf, sizeof buf, "%.16e", x);
    digits[0] = '\0';
    *exp10 = 0;
}

/* repr(x) of a Python float into out (>= 40 chars). */
static void py_repr(double x, char *out)
{
    char digits[32];
    int e, n, decpt;
    char *o = out;
    if (x != x) {
        strcpy(out, "nan");
        return;
    }
    if (isinf(x)) {
        strcpy(out, x > 0 ? "inf" : "-inf");
        return;
    }
    if (signbit(x)) {
        *o++ = '-';
        x = -x;
    }
    if (x == 0.0) {
        strcpy(o, "0.0");
        return;
    }
    shortest_digits(x, digits, &e);
    n = (int)strlen(digits);
    decpt = e + 1;
    if (decpt <= -4 || decpt > 16) {
        *o++ = digits[0];
        if (n > 1) {
            *o++ = '.';
            memcpy(o, digits + 1, (size_t)(n - 1));
            o += n - 1;
        }
        sprintf(o, "e%c%02d", e < 0 ? '-' : '+', e < 0 ? -e : e);
    } else if (decpt <= 0) {
        *o++ = '0';
        *o++ = '.';
        memset(o, '0', (size_t)(-decpt));
        o += -decpt;
        strcpy(o, digits);
    } else if (decpt >= n) {
        memcpy(o, digits, (size_t)n);
        o += n;
        memset(o, '0', (size_t)(decpt - n));
        o += decpt - n;
        strcpy(o, ".0");
    } else {
        memcpy(o, digits, (size_t)decpt);
        o += decpt;
        *o++ = '.';
        strcpy(o, digits + decpt);
    }
}

/* ------------------------------------------------------------ messages (core_problem.h) */

static void message(const core_problem *why, char *out, size_t size)
{
    char a[48], b[48], c[48];
    const char *name = why->name != NULL ? why->name : "?";
    py_repr(why->value[0], a);
    py_repr(why->value[1], b);
    py_repr(why->value[2], c);
    switch (why->code) {
    case CORE_NOT_FINITE:
        snprintf(out, size, "%s = %s: expected a finite number", name, a);
        break;
    case CORE_NOT_POSITIVE:
        snprintf(out, size, "%s = %s: expected a finite value > 0", name, a);
        break;
    case CORE_NEGATIVE:
        snprintf(out, size, "%s = %s: expected a finite value >= 0", name, a);
        break;
    case CORE_NOT_COUNT:
        snprintf(out, size, "%s = %.0f: expected an integer >= 1", name, why->value[0]);
        break;
    case CORE_TOO_MANY_EVENTS:
        snprintf(out, size, "Coulomb friction: more than %.0f stick/slip events in one step of"
                 " %s s at t = %s s", why->value[0], b, c);
        break;
    default:
        snprintf(out, size, "code %d", (int)why->code);
        break;
    }
}

/* ------------------------------------------------------------ I/O */

static double num(char **s)
{
    char *tok = strtok(*s, " \t\r\n");
    *s = NULL;
    if (tok == NULL) {
        fprintf(stderr, "motor_driver: missing number\n");
        exit(2);
    }
    return strtod(tok, NULL);
}

static long long integer(char **s)
{
    char *tok = strtok(*s, " \t\r\n");
    *s = NULL;
    if (tok == NULL) {
        fprintf(stderr, "motor_driver: missing integer\n");
        exit(2);
    }
    return strtoll(tok, NULL, 10);
}

static void read_motor_params(char **s, motor_params *p)
{
    p->tau_m_s = num(s);
    p->tau_a_s = num(s);
    p->k_v = num(s);
    p->inertia_kgm2 = num(s);
    p->supply_v = num(s);
    p->coulomb_nm = num(s);
    p->counts_per_rev = (int32_t)integer(s);
    p->noise_std_rad_s = num(s);
    p->seed = (int32_t)integer(s);
}

static void print_motor_params(const motor_params *p)
{
    printf(" %a %a %a %a %a %a %" PRId32 " %a %" PRId32, p->tau_m_s, p->tau_a_s, p->k_v,
           p->inertia_kgm2, p->supply_v, p->coulomb_nm, p->counts_per_rev, p->noise_std_rad_s,
           p->seed);
}

static void print_motor(const motor *m)
{
    printf(" M %a %a %a %a %a %a %" PRId64 " %" PRId64 " %a %a %d %a %a %a %a %a %a %a %a %a",
           m->omega, m->omega_meas, m->theta, m->current, m->voltage, m->time_s, motor_counts(m),
           m->counts_last, m->elapsed_s, m->step_rad, (int)m->rng.has_gauss_next,
           m->rng.gauss_next, m->r_ohm, m->a12, m->a21, m->a22, m->sigma, m->det, m->delta2,
           m->delta);
}

static void print_robot(const robot *b)
{
    printf(" R %a %a %a %a %a %a", b->x, b->y, b->theta, b->time_s, robot_v(b),
           robot_yaw_rate(b));
    print_motor(&b->left);
    print_motor(&b->right);
}

static void print_err_head(const core_problem *why)
{
    printf("err %d %s %a %a %a %a", (int)why->code, why->name != NULL ? why->name : "-",
           why->value[0], why->value[1], why->value[2], why->value[3]);
}

static void print_err_tail(const core_problem *why)
{
    char text[512];
    message(why, text, sizeof text);
    printf("\t%s\n", text);
}

int main(void)
{
    static char line[8192];
    static motor m;
    static robot b;
    static py_random rng;
    int have_motor = 0, have_robot = 0;
    py_random_seed(&rng, 0);
    while (fgets(line, sizeof line, stdin) != NULL) {
        char *s = line;
        char *cmd = strtok(s, " \t\r\n");
        s = NULL;
        if (cmd == NULL) {
            continue;
        }
        if (strcmp(cmd, "motor") == 0) {
            motor_params p;
            core_problem why;
            double omega0, theta0;
            read_motor_params(&s, &p);
            omega0 = num(&s);
            theta0 = num(&s);
            if (motor_init(&m, &p, omega0, theta0, &why) != CORE_OK) {
                print_err_head(&why);
                print_err_tail(&why);
            } else {
                have_motor = 1;
                printf("ok");
                print_motor(&m);
                printf("\n");
            }
        } else if (strcmp(cmd, "mstep") == 0 || strcmp(cmd, "mreset") == 0
                   || strcmp(cmd, "mstate") == 0) {
            core_code rc = CORE_OK;
            if (!have_motor) {
                fprintf(stderr, "motor_driver: no motor\n");
                return 2;
            }
            if (cmd[1] == 's' && cmd[2] == 't' && cmd[3] == 'e') {
                double h = num(&s), v = num(&s), load = num(&s);
                int sample = (int)integer(&s);
                rc = motor_step(&m, h, v, load, sample);
            } else if (cmd[1] == 'r') {
                motor_reset(&m);
            }
            if (rc != CORE_OK) {
                print_err_head(&m.problem);
                print_motor(&m);
                print_err_tail(&m.problem);
            } else {
                printf("ok");
                print_motor(&m);
                printf("\n");
            }
        } else if (strcmp(cmd, "robot") == 0) {
            robot_params p;
            core_problem why;
            double x0, y0, theta0;
            p.wheel_radius_m = num(&s);
            p.track_m = num(&s);
            p.substep_s = num(&s);
            read_motor_params(&s, &p.left);
            read_motor_params(&s, &p.right);
            x0 = num(&s);
            y0 = num(&s);
            theta0 = num(&s);
            if (robot_init(&b, &p, x0, y0, theta0, &why) != CORE_OK) {
                print_err_head(&why);
                print_err_tail(&why);
            } else {
                have_robot = 1;
                printf("ok");
                print_robot(&b);
                printf("\n");
            }
        } else if (strcmp(cmd, "rstep") == 0 || strcmp(cmd, "rreset") == 0
                   || strcmp(cmd, "rstate") == 0) {
            core_code rc = CORE_OK;
            if (!have_robot) {
                fprintf(stderr, "motor_driver: no robot\n");
                return 2;
            }
            if (cmd[1] == 's' && cmd[2] == 't' && cmd[3] == 'e') {
                double h = num(&s), vl = num(&s), vr = num(&s), ll = num(&s), lr = num(&s);
                int sample = (int)integer(&s);
                rc = robot_step(&b, h, vl, vr, ll, lr, sample);
            } else if (cmd[1] == 'r') {
                robot_reset(&b);
            }
            if (rc != CORE_OK) {
                print_err_head(&b.problem);
                print_robot(&b);
                print_err_tail(&b.problem);
            } else {
                printf("ok");
                print_robot(&b);
                printf("\n");
            }
        } else if (strcmp(cmd, "mdefaults") == 0) {
            motor_params p;
            motor_default_params(&p);
            printf("ok");
            print_motor_params(&p);
            printf(" %a %a\n", motor_resistance(&p), motor_inductance(&p));
        } else if (strcmp(cmd, "rdefaults") == 0) {
            robot_params p;
            robot_default_params(&p);
            printf("ok %a %a %a", p.wheel_radius_m, p.track_m, p.substep_s);
            print_motor_params(&p.left);
            print_motor_params(&p.right);
            printf("\n");
        } else if (strcmp(cmd, "seed") == 0) {
            py_random_seed(&rng, (int64_t)integer(&s));
            printf("ok\n");
        } else if (strcmp(cmd, "random") == 0) {
            printf("ok %a\n", py_random_random(&rng));
        } else if (strcmp(cmd, "gauss") == 0) {
            double mu = num(&s), sigma = num(&s);
            printf("ok %a\n", py_random_gauss(&rng, mu, sigma));
        } else if (strcmp(cmd, "state") == 0) {
            int i;
            printf("ok %d %d %a", (int)rng.index, (int)rng.has_gauss_next, rng.gauss_next);
            for (i = 0; i < PY_RANDOM_N; i++) {
                printf(" %" PRIu32, rng.mt[i]);
            }
            printf("\n");
        } else if (strcmp(cmd, "repr") == 0) {
            char text[48];
            py_repr(num(&s), text);
            printf("ok %s\n", text);
        } else {
            fprintf(stderr, "motor_driver: unknown command %s\n", cmd);
            return 2;
        }
        fflush(stdout);
    }
    return 0;
}
