/* robot_core.h: the differential-drive robot, two DC motors (parameters per side) and
 * unicycle kinematics, as emc_fmu/robot.py, operation for operation:
 *   v = r (w_R + w_L) / 2,  yaw_rate = r (w_R - w_L) / track,
 * heading exact from the wheel angles, position over sub-steps of at most substep_s along the
 * constant-curvature arc of each sub-step.
 *
 * C99; no heap, no I/O, no global state; <math.h> only.
 */
#ifndef EMC_ROBOT_CORE_H
#define EMC_ROBOT_CORE_H

#include "core_problem.h"
#include "motor_core.h"

typedef struct {
    double wheel_radius_m;   /* m */
    double track_m;          /* distance between the wheel contact points, m */
    double substep_s;        /* longest kinematics sub-step, s */
    motor_params left, right;
} robot_params;

typedef struct {
    robot_params p;
    core_problem problem;
    motor left, right;
    double x, y, theta, time_s;
    double x0, y0, theta0;
} robot;

/* The defaults of RobotParams (left seed 1, right seed 2). */
void robot_default_params(robot_params *p);
/* CORE_OK or the first bad parameter: the left motor's, then the right's (names prefixed
 * "left." / "right."), then wheel_radius, track, substep. */
core_code robot_check_params(const robot_params *p, core_problem *why);
core_code robot_init(robot *b, const robot_params *p, double x0, double y0, double theta0,
                     core_problem *why);
void robot_reset(robot *b);
/* Advance h seconds with the wheel voltages and load torques held; read both encoders at the
 * end when sample is non-zero. On failure b->problem says why. */
core_code robot_step(robot *b, double h, double v_left, double v_right, double load_left,
                     double load_right, int sample);
double robot_v(const robot *b);          /* linear speed, m/s */
double robot_yaw_rate(const robot *b);   /* angular speed, rad/s */

#endif
