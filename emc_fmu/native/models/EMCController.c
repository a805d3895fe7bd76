/* EMCController: the FMU's variables onto the EMC core (core/emc_core.h). No FMI here. */
#include "emc_core.h"
#include "model.h"
#include "model_config.h"

const size_t model_state_size = sizeof(emc_controller);

core_code model_build(void *state, const double *real, const int32_t *integer,
                      core_problem *why) {
    emc_params p;
    p.tau_m_s = real[VR_tau_m];
    p.k_v = real[VR_k_v];
    p.supply_v = real[VR_supply_v];
    p.mu_r = real[VR_mu_R];
    p.mu_k[0] = real[VR_mu_K1];
    p.mu_k[1] = real[VR_mu_K2];
    p.mu_n[0] = real[VR_mu_N1];
    p.mu_n[1] = real[VR_mu_N2];
    p.mu_n[2] = real[VR_mu_N3];
    p.exact = integer[VR_exact_discretization] != 0;
    p.disturbance_rejection = integer[VR_disturbance_rejection] != 0;
    p.ts_initial_s = real[VR_ts_initial];
    return emc_init((emc_controller *)state, &p, 0.0, 0.0, why);
}

core_code model_step(void *state, const double *real, const int32_t *integer, double t,
                     double h, core_problem *why) {
    /* causal: the command for [t, t + h) uses t and the past, never h */
    emc_controller *c = (emc_controller *)state;
    double u;
    core_code code = emc_update(c, t, real[VR_y], real[VR_r], integer[VR_y_valid] != 0, &u);
    (void)h;
    if (code != CORE_OK) *why = c->problem;
    return code;
}

void model_outputs(const void *state, double *real, int32_t *integer) {
    const emc_controller *c = (const emc_controller *)state;
    real[VR_u] = c->u;
    real[VR_u_bar] = c->u_bar;
    real[VR_u_trk] = c->u_trk;
    real[VR_u_d] = c->u_d;
    real[VR_y_m] = c->omega_m;
    real[VR_e_m] = c->e_m;
    real[VR_y_bar] = c->y_bar;
    real[VR_x_d1] = c->x_d1;
    real[VR_x_d2] = c->x_d2;
    real[VR_interval] = c->interval_s;
    integer[VR_saturated] = emc_saturated(c);
    integer[VR_n_lost] = c->n_lost;
}
