/* core_problem.h: how an embeddable core says what went wrong.
 *
 * The cores build no strings, print nothing and allocate nothing: a failing call fills a
 * core_problem (the code, the quantity's name as the Python models name it, and the numbers
 * involved) and returns its code. Whoever embeds the core turns it into text if it wants to:
 * the FMI layer (emc_fmu/native/fmi2/) writes exactly the messages of the Python models.
 *
 * Codes and the message each one stands for (value[i] are the numbers, in order):
 *   CORE_NOT_FINITE      "<name> = <value0>: expected a finite number"
 *   CORE_NOT_POSITIVE    "<name> = <value0>: expected a finite value > 0"
 *   CORE_NEGATIVE        "<name> = <value0>: expected a finite value >= 0"
 *   CORE_NOT_EIGENVALUE  "<name> = <value0>: expected a continuous-time eigenvalue < 0 (rad/s)"
 *   CORE_NOT_COUNT       "<name> = <value0>: expected an integer >= 1"
 *   CORE_NOT_AFTER       "t = <value0>: expected a time after the previous update at t = <value1>
 *                         (elapsed interval <value2> s must be > 0)"
 *   CORE_DIVERGED        "internal model diverged: omega_m = <value0>, x_d1 = <value1> after an
 *                         interval of <value2> s" and, when value3 > 0, "; forward Euler is
 *                         unstable for intervals > 2 tau_m = <value3> s: use the exact
 *                         discretisation or a larger design tau_m"
 *   CORE_TOO_MANY_EVENTS "Coulomb friction: more than <value0> stick/slip events in one step of
 *                         <value1> s at t = <value2> s"
 * A state is left unchanged by a call that fails, except after CORE_TOO_MANY_EVENTS (the motor
 * has advanced through the events it resolved, as the Python model does).
 *
 * C99, freestanding apart from <math.h> in the .c files.
 */
#ifndef EMC_CORE_PROBLEM_H
#define EMC_CORE_PROBLEM_H

typedef enum {
    CORE_OK = 0,
    CORE_NOT_FINITE,
    CORE_NOT_POSITIVE,
    CORE_NEGATIVE,
    CORE_NOT_EIGENVALUE,
    CORE_NOT_COUNT,
    CORE_NOT_AFTER,
    CORE_DIVERGED,
    CORE_TOO_MANY_EVENTS
} core_code;

typedef struct {
    core_code code;
    const char *name;   /* e.g. "tau_m", "mu_K[0]", "y", "V_left" (a string literal), or 0 */
    double value[4];
} core_problem;

#endif
