/* DiffDriveRobot: the FMU's variables onto the robot core (core/robot_core.h). No FMI here. */
#include "model.h"
#include "model_config.h"
#include "robot_core.h"

const size_t model_state_size = sizeof(robot);

#define MOTOR_PARAMS(side, p)                                                                \
    do {                                                                                     \
        (p).tau_m_s = real[VR_##side##_tau_m];                                               \
        (p).tau_a_s = real[VR_##side##_tau_a];                                               \
        (p).k_v = real[VR_##side##_k_v];                                                     \
        (p).inertia_kgm2 = real[VR_##side##_inertia];                                        \
        (p).supply_v = real[VR_##side##_supply_v];                                           \
        (p).coulomb_nm = real[VR_##side##_coulomb_friction];                                 \
        (p).counts_per_rev = integer[VR_##side##_counts_per_rev];                            \
        (p).noise_std_rad_s = real[VR_##side##_noise_std];                                   \
        (p).seed = integer[VR_##side##_seed];                                                \
    } while (0)

core_code model_build(void *state, const double *real, const int32_t *integer,
                      core_problem *why) {
    robot_params p;
    MOTOR_PARAMS(left, p.left);
    MOTOR_PARAMS(right, p.right);
    p.wheel_radius_m = real[VR_wheel_radius];
    p.track_m = real[VR_track];
    p.substep_s = real[VR_substep];
    /* checks the parameters (left motor, right motor, geometry), then the initial pose */
    return robot_init((robot *)state, &p, real[VR_x0], real[VR_y0], real[VR_theta0], why);
}

core_code model_step(void *state, const double *real, const int32_t *integer, double t,
                     double h, core_problem *why) {
    robot *b = (robot *)state;
    core_code code = robot_step(b, h, real[VR_V_left], real[VR_V_right], real[VR_load_left],
                                real[VR_load_right], integer[VR_sample] != 0);
    (void)t;
    if (code != CORE_OK) *why = b->problem;
    return code;
}

void model_outputs(const void *state, double *real, int32_t *integer) {
    const robot *b = (const robot *)state;
    (void)integer;
    real[VR_omega_left] = b->left.omega;
    real[VR_omega_right] = b->right.omega;
    real[VR_omega_left_meas] = b->left.omega_meas;
    real[VR_omega_right_meas] = b->right.omega_meas;
    real[VR_x] = b->x;
    real[VR_y] = b->y;
    real[VR_theta] = b->theta;
    real[VR_v] = robot_v(b);
    real[VR_yaw_rate] = robot_yaw_rate(b);
}
