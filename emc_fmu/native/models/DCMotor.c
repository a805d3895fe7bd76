/* DCMotor: the FMU's variables onto the motor core (core/motor_core.h). No FMI here. */
#include "model.h"
#include "model_config.h"
#include "motor_core.h"

const size_t model_state_size = sizeof(motor);

/* The encoder count as an FMI Integer (int32), clipped at its range. */
static int32_t as_int32(int64_t n) {
    return n > INT32_MAX ? INT32_MAX : n < INT32_MIN ? INT32_MIN : (int32_t)n;
}

core_code model_build(void *state, const double *real, const int32_t *integer,
                      core_problem *why) {
    motor_params p;
    p.tau_m_s = real[VR_tau_m];
    p.tau_a_s = real[VR_tau_a];
    p.k_v = real[VR_k_v];
    p.inertia_kgm2 = real[VR_inertia];
    p.supply_v = real[VR_supply_v];
    p.coulomb_nm = real[VR_coulomb_friction];
    p.counts_per_rev = integer[VR_counts_per_rev];
    p.noise_std_rad_s = real[VR_noise_std];
    p.seed = integer[VR_seed];
    return motor_init((motor *)state, &p, real[VR_omega0], real[VR_theta0], why);
}

core_code model_step(void *state, const double *real, const int32_t *integer, double t,
                     double h, core_problem *why) {
    motor *m = (motor *)state;
    core_code code = motor_step(m, h, real[VR_V], real[VR_load_torque], integer[VR_sample] != 0);
    (void)t;
    if (code != CORE_OK) *why = m->problem;
    return code;
}

void model_outputs(const void *state, double *real, int32_t *integer) {
    const motor *m = (const motor *)state;
    real[VR_omega] = m->omega;
    real[VR_omega_meas] = m->omega_meas;
    real[VR_theta] = m->theta;
    real[VR_current] = m->current;
    real[VR_voltage] = m->voltage;
    integer[VR_counts] = as_int32(motor_counts(m));
}
