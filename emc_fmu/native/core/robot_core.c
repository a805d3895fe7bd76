/* robot_core.c: the differential-drive robot of emc_fmu/robot.py, operation for operation
 * (two motor_core motors, exact heading from the wheel angles, position along the constant-
 * curvature arc of each sub-step).
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "core_checks.h"
#include "robot_core.h"

/* A motor parameter's name and its names on each side of the robot. */
typedef struct {
    const char *plain, *left, *right;
} side_names;

static const side_names SIDE_NAMES[] = {
    {"tau_m", "left.tau_m", "right.tau_m"},
    {"tau_a", "left.tau_a", "right.tau_a"},
    {"k_v", "left.k_v", "right.k_v"},
    {"inertia", "left.inertia", "right.inertia"},
    {"supply_v", "left.supply_v", "right.supply_v"},
    {"coulomb_friction", "left.coulomb_friction", "right.coulomb_friction"},
    {"noise_std", "left.noise_std", "right.noise_std"},
    {"counts_per_rev", "left.counts_per_rev", "right.counts_per_rev"},
};

static int same_name(const char *a, const char *b)
{
    if (a == NULL || b == NULL) {
        return a == b;
    }
    while (*a != '\0' && *a == *b) {
        a++;
        b++;
    }
    return *a == *b;
}

/* The prefixed literal for the name motor_check_params gave (always one of the table). */
static const char *side_name(const char *plain, int right)
{
    size_t k;
    for (k = 0; k < sizeof SIDE_NAMES / sizeof SIDE_NAMES[0]; k++) {
        if (same_name(plain, SIDE_NAMES[k].plain)) {
            return right ? SIDE_NAMES[k].right : SIDE_NAMES[k].left;
        }
    }
    return plain;
}

void robot_default_params(robot_params *p)
{
    /* emc_fmu/constants.py WHEEL_RADIUS_M, TRACK_M; RobotParams: substep 1 ms, default motors
     * seeded 1 (left) and 2 (right) */
    p->wheel_radius_m = 0.033;
    p->track_m = 0.16;
    p->substep_s = 0.001;
    motor_default_params(&p->left);
    p->left.seed = 1;
    motor_default_params(&p->right);
    p->right.seed = 2;
}

core_code robot_check_params(const robot_params *p, core_problem *why)
{
    core_problem side;
    core_code rc;
    if ((rc = motor_check_params(&p->left, &side)) != CORE_OK) {
        core_set(why, rc, side_name(side.name, 0), side.value[0], 0.0, 0.0, 0.0);
        return rc;
    }
    if ((rc = motor_check_params(&p->right, &side)) != CORE_OK) {
        core_set(why, rc, side_name(side.name, 1), side.value[0], 0.0, 0.0, 0.0);
        return rc;
    }
    if ((rc = core_positive("wheel_radius", p->wheel_radius_m, why)) != CORE_OK
        || (rc = core_positive("track", p->track_m, why)) != CORE_OK
        || (rc = core_positive("substep", p->substep_s, why)) != CORE_OK) {
        return rc;
    }
    return CORE_OK;
}

core_code robot_init(robot *b, const robot_params *p, double x0, double y0, double theta0,
                     core_problem *why)
{
    core_code rc;
    if ((rc = robot_check_params(p, why)) != CORE_OK
        || (rc = core_finite("x0", x0, why)) != CORE_OK
        || (rc = core_finite("y0", y0, why)) != CORE_OK
        || (rc = core_finite("theta0", theta0, why)) != CORE_OK) {
        return rc;
    }
    /* the parameters are checked: the motors start (DCMotor(params.left), omega0 = theta0 = 0) */
    if ((rc = motor_init(&b->left, &p->left, 0.0, 0.0, why)) != CORE_OK
        || (rc = motor_init(&b->right, &p->right, 0.0, 0.0, why)) != CORE_OK) {
        return rc;
    }
    b->p = *p;
    core_set(&b->problem, CORE_OK, NULL, 0.0, 0.0, 0.0, 0.0);
    b->x0 = x0;
    b->y0 = y0;
    b->theta0 = theta0;
    robot_reset(b);
    return CORE_OK;
}

/* DiffDriveRobot.reset */
void robot_reset(robot *b)
{
    motor_reset(&b->left);
    motor_reset(&b->right);
    b->x = b->x0;
    b->y = b->y0;
    b->theta = b->theta0;
    b->time_s = 0.0;
}

/* robot._sinc */
static double sinc(double x)
{
    if (fabs(x) < 1e-4) {
        return 1.0 - x * x / 6.0;
    }
    return sin(x) / x;
}

/* DiffDriveRobot.step */
core_code robot_step(robot *b, double h, double v_left, double v_right, double load_left,
                     double load_right, int sample)
{
    core_code rc;
    double r, track, n, dt;
    int64_t k;
    if ((rc = core_positive("h", h, &b->problem)) != CORE_OK
        || (rc = core_finite("V_left", v_left, &b->problem)) != CORE_OK
        || (rc = core_finite("V_right", v_right, &b->problem)) != CORE_OK
        || (rc = core_finite("load_left", load_left, &b->problem)) != CORE_OK
        || (rc = core_finite("load_right", load_right, &b->problem)) != CORE_OK) {
        return rc;
    }
    r = b->p.wheel_radius_m;
    track = b->p.track_m;
    /* n = max(1, math.ceil(h / substep - 1e-9)): an integer, exact as a double */
    n = ceil(h / b->p.substep_s - 1e-9);
    if (!(n > 1.0)) {
        n = 1.0;
    }
    dt = h / n;
    for (k = 0; (double)k < n; k++) {
        int last = (double)k == n - 1.0;
        double phi_l = b->left.theta, phi_r = b->right.theta;
        double ds, dpsi, chord, mid;
        if ((rc = motor_step(&b->left, dt, v_left, load_left, sample && last)) != CORE_OK) {
            b->problem = b->left.problem;
            return rc;
        }
        if ((rc = motor_step(&b->right, dt, v_right, load_right, sample && last)) != CORE_OK) {
            b->problem = b->right.problem;
            return rc;
        }
        ds = 0.5 * r * ((b->right.theta - phi_r) + (b->left.theta - phi_l));
        dpsi = r * ((b->right.theta - phi_r) - (b->left.theta - phi_l)) / track;
        chord = ds * sinc(0.5 * dpsi);
        mid = b->theta + 0.5 * dpsi;
        b->x += chord * cos(mid);
        b->y += chord * sin(mid);
        b->theta += dpsi;
    }
    b->time_s += h;
    return CORE_OK;
}

/* DiffDriveRobot.v */
double robot_v(const robot *b)
{
    return b->p.wheel_radius_m * 0.5 * (b->right.omega + b->left.omega);
}

/* DiffDriveRobot.yaw_rate */
double robot_yaw_rate(const robot *b)
{
    return b->p.wheel_radius_m * (b->right.omega - b->left.omega) / b->p.track_m;
}
