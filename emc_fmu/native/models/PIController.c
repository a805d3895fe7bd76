/* PIController: the FMU's variables onto the PI core (core/pi_core.h). No FMI here. */
#include "model.h"
#include "model_config.h"
#include "pi_core.h"

const size_t model_state_size = sizeof(pi_controller);

core_code model_build(void *state, const double *real, const int32_t *integer,
                      core_problem *why) {
    pi_params p;
    (void)integer;
    p.kp = real[VR_Kp];
    p.ki = real[VR_Ki];
    p.supply_v = real[VR_supply_v];
    return pi_init((pi_controller *)state, &p, why);
}

core_code model_step(void *state, const double *real, const int32_t *integer, double t,
                     double h, core_problem *why) {
    pi_controller *c = (pi_controller *)state;
    double u;
    core_code code = pi_update(c, t, real[VR_y], real[VR_r], integer[VR_y_valid] != 0, &u);
    (void)h;
    if (code != CORE_OK) *why = c->problem;
    return code;
}

void model_outputs(const void *state, double *real, int32_t *integer) {
    const pi_controller *c = (const pi_controller *)state;
    real[VR_u] = c->u;
    real[VR_u_trk] = c->u_trk;
    real[VR_u_p] = c->u_p;
    real[VR_u_i] = c->u_i;
    real[VR_e] = c->e;
    integer[VR_n_lost] = c->n_lost;
}
