/* fmi2_messages.c: the messages of a native EMC FMU, worded as the pythonfmu kind words them.
 *
 * Every message names the instance, the call and the values, e.g.
 *   "motor: doStep(currentCommunicationPoint=0.03, communicationStepSize=0.01) refused:
 *    expected currentCommunicationPoint = 0.02 (the end of the previous step) but was 0.03"
 * Floats are written as Python writes them (repr, or format '.16g'), so that one test suite
 * reads the messages of both kinds. Errors always reach the host; messages below fmi2Error only
 * when it turned logging on and, if it named categories, only of those categories.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_layer.h"

const char *const LOG_CATEGORIES[N_LOG_CATEGORIES] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll"};

static const char *category_of(fmi2Status status) {
    switch (status) {
    case fmi2Warning: return LOG_CATEGORIES[0];
    case fmi2Discard: return LOG_CATEGORIES[1];
    case fmi2Error: return LOG_CATEGORIES[2];
    case fmi2Fatal: return LOG_CATEGORIES[3];
    default: return LOG_CATEGORIES[4];
    }
}

static int wanted(const instance *c, fmi2Status status, const char *category) {
    size_t i;
    if (status >= fmi2Error) return 1;
    if (!c->logging) return 0;
    if (c->categories == 0) return 1;
    for (i = 0; i < N_LOG_CATEGORIES; i++)
        if ((c->categories & (1u << i)) && strcmp(category, LOG_CATEGORIES[i]) == 0) return 1;
    return 0;
}

void deliver(const instance *c, fmi2Status status, const char *text) {
    /* the host's logger takes a printf format: hand it the text with every '%' doubled */
    char escaped[2 * MESSAGE_TEXT + 1];
    const char *category = category_of(status);
    size_t i, j;
    if (!c->host.logger || !wanted(c, status, category)) return;
    for (i = 0, j = 0; text[i] && j + 2 < sizeof escaped; i++) {
        escaped[j++] = text[i];
        if (text[i] == '%') escaped[j++] = '%';
    }
    escaped[j] = '\0';
    c->host.logger(c->host.componentEnvironment, c->name, status, category, escaped);
}

static void vmessage(const instance *c, char *out, size_t n, const char *fmt, va_list ap) {
    int k = snprintf(out, n, "%s: ", c->name);
    if (k < 0 || (size_t)k >= n) k = 0;
    vsnprintf(out + k, n - (size_t)k, fmt, ap);
}

fmi2Status refuse(const instance *c, fmi2Status status, const char *fmt, ...) {
    char text[MESSAGE_TEXT];
    va_list ap;
    va_start(ap, fmt);
    vmessage(c, text, sizeof text, fmt, ap);
    va_end(ap);
    deliver(c, status, text);
    return status;
}

fmi2Status fail(instance *c, const char *fmt, ...) {
    char text[MESSAGE_TEXT];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(c->s->failure, sizeof c->s->failure, fmt, ap);
    va_end(ap);
    c->s->failed = 1;
    snprintf(text, sizeof text, "%s: %s", c->name, c->s->failure);
    deliver(c, fmi2Error, text);
    return fmi2Error;
}

/* ------------------------------------------------------------------ Python's float formats */

const char *py_repr(double x, char buf[32]) {
    char e[40], digits[20];
    const char *p;
    int precision, exponent, decpt, nd = 0, k = 0, i;
    if (isnan(x)) return strcpy(buf, "nan");
    if (isinf(x)) return strcpy(buf, x > 0 ? "inf" : "-inf");
    /* the shortest digits that read back as x (what repr gives) */
    for (precision = 1; precision < 17; precision++) {
        snprintf(e, sizeof e, "%.*e", precision - 1, x);
        if (strtod(e, NULL) == x) break;
    }
    snprintf(e, sizeof e, "%.*e", precision - 1, x);
    p = e;
    if (*p == '-') { buf[k++] = '-'; p++; }
    for (; *p && *p != 'e'; p++)
        if (*p != '.') digits[nd++] = *p;
    while (nd > 1 && digits[nd - 1] == '0') nd--;
    digits[nd] = '\0';
    exponent = atoi(p + 1);
    decpt = x == 0.0 ? 1 : exponent + 1;
    if (decpt <= -4 || decpt > 16) {       /* 1e-05, 1.5e+16 */
        buf[k++] = digits[0];
        if (nd > 1) {
            buf[k++] = '.';
            for (i = 1; i < nd; i++) buf[k++] = digits[i];
        }
        snprintf(buf + k, 32 - (size_t)k, "e%c%02d", decpt - 1 < 0 ? '-' : '+', abs(decpt - 1));
        return buf;
    }
    if (decpt <= 0) {                       /* 0.000123 */
        buf[k++] = '0';
        buf[k++] = '.';
        for (i = 0; i < -decpt; i++) buf[k++] = '0';
        for (i = 0; i < nd; i++) buf[k++] = digits[i];
    } else if (decpt >= nd) {               /* 120.0 */
        for (i = 0; i < nd; i++) buf[k++] = digits[i];
        for (i = nd; i < decpt; i++) buf[k++] = '0';
        buf[k++] = '.';
        buf[k++] = '0';
    } else {                                /* 1.25 */
        for (i = 0; i < nd; i++) {
            if (i == decpt) buf[k++] = '.';
            buf[k++] = digits[i];
        }
    }
    buf[k] = '\0';
    return buf;
}

const char *py_g16(double x, char buf[32]) {
    if (isnan(x)) return strcpy(buf, "nan");       /* C may write "-nan" */
    snprintf(buf, 32, "%.16g", x);
    return buf;
}

int py_isclose(double a, double b, double rel, double abs_tol) {
    double diff;
    if (a == b) return 1;
    if (isinf(a) || isinf(b)) return 0;
    diff = fabs(b - a);
    return diff <= fabs(rel * b) || diff <= fabs(rel * a) || diff <= abs_tol;
}

void problem_text(const core_problem *p, char *out, size_t n) {
    char a[32], b[32], c[32];
    const char *name = p->name ? p->name : "?";
    switch (p->code) {
    case CORE_NOT_FINITE:
        snprintf(out, n, "%s = %s: expected a finite number", name, py_repr(p->value[0], a));
        break;
    case CORE_NOT_POSITIVE:
        snprintf(out, n, "%s = %s: expected a finite value > 0", name, py_repr(p->value[0], a));
        break;
    case CORE_NEGATIVE:
        snprintf(out, n, "%s = %s: expected a finite value >= 0", name, py_repr(p->value[0], a));
        break;
    case CORE_NOT_EIGENVALUE:
        snprintf(out, n, "%s = %s: expected a continuous-time eigenvalue < 0 (rad/s)", name,
                 py_repr(p->value[0], a));
        break;
    case CORE_NOT_COUNT:
        snprintf(out, n, "%s = %.0f: expected an integer >= 1", name, p->value[0]);
        break;
    case CORE_NOT_AFTER:
        snprintf(out, n, "t = %s: expected a time after the previous update at t = %s (elapsed"
                 " interval %s s must be > 0)", py_repr(p->value[0], a), py_repr(p->value[1], b),
                 py_repr(p->value[2], c));
        break;
    case CORE_DIVERGED: {
        int k = snprintf(out, n, "internal model diverged: omega_m = %s, x_d1 = %s after an"
                         " interval of %s s", py_repr(p->value[0], a), py_repr(p->value[1], b),
                         py_repr(p->value[2], c));
        if (p->value[3] > 0.0 && k > 0 && (size_t)k < n)
            snprintf(out + k, n - (size_t)k, "; forward Euler is unstable for intervals > 2 tau_m ="
                     " %.4g s: use the exact discretisation or a larger design tau_m", p->value[3]);
        break;
    }
    case CORE_TOO_MANY_EVENTS:
        snprintf(out, n, "Coulomb friction: more than %.0f stick/slip events in one step of %s s"
                 " at t = %s s", p->value[0], py_repr(p->value[1], a), py_repr(p->value[2], b));
        break;
    default:
        snprintf(out, n, "%s: unexpected problem code %d", name, (int)p->code);
    }
}
