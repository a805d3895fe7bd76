/* emc_core.h: Embedded Model Control of one DC motor, for firmware as for the FMU.
 *
 * The same controller as emc_fmu/emc.py (and emc_fmu/discretize.py), operation for operation,
 * so that both give the same numbers. Per sampling instant t_k, emc_update:
 *   1. takes the interval elapsed since the previous update, h = t_k - t_{k-1} (never the
 *      length of the interval about to start);
 *   2. propagates the internal model [omega_m, x_d1, x_d2] over h with the command really
 *      applied and the noise estimate of the previous model error (gains placed at
 *      exp(mu_N h)), the reference dynamics exp(mu_R h) and the integral of the tracking PI
 *      (frozen while the command it would push further is saturated);
 *   3. forms the model error e_m = y - omega_m (0 when y_valid is 0: a lost measurement, the
 *      model runs open loop);
 *   4. re-computes every gain from the continuous-time eigenvalues and issues
 *      u = u_bar + u_trk - u_d, saturated at +/- supply_v.
 *
 * Use:
 *     emc_params p;  emc_controller c;  core_problem why;  double u;
 *     emc_default_params(&p);                       (the paper's values; change what you need)
 *     if (emc_init(&c, &p, &why) != CORE_OK) ...    (why names the bad parameter)
 *     every sample:  if (emc_update(&c, t, y, r, y_valid, &u) != CORE_OK) ... (c.problem says)
 *
 * C99; no heap, no I/O, no global state; <math.h> only. Times in s, speeds in rad/s, V.
 */
#ifndef EMC_CORE_H
#define EMC_CORE_H

#include <stdint.h>

#include "core_problem.h"

typedef struct {
    double tau_m_s;         /* mechanical time constant of the internal model (design value), s */
    double k_v;             /* back-EMF constant of the internal model, V/(rad/s) */
    double supply_v;        /* command limit, V */
    double mu_r;            /* reference-dynamics eigenvalue, rad/s (< 0) */
    double mu_k[2];         /* tracking-feedback eigenvalues, rad/s (< 0) */
    double mu_n[3];         /* noise-estimator eigenvalues, rad/s (< 0) */
    int32_t exact;          /* 1: exact (ZOH) internal model; 0: forward Euler (the paper) */
    int32_t disturbance_rejection;  /* 1: subtract u_d = M x_d from the command */
    double ts_initial_s;    /* interval assumed for the gains of the very first command, s */
} emc_params;

typedef struct {
    emc_params p;
    core_problem problem;   /* why the last failing call failed */
    int32_t started;        /* 0 until the first update */
    double t_last;          /* time of the previous update, s */
    double omega_m, x_d1, x_d2;  /* internal model: speed (rad/s), disturbance (rad/s^2, rad/s^3) */
    double y_bar;           /* reference trajectory, rad/s */
    double v;               /* integral part of u_trk, V */
    double r_last;          /* reference of the previous update, rad/s */
    double e_bar;           /* tracking error y_bar - omega_m, rad/s */
    double e_m;             /* model error y - omega_m (0 when lost), rad/s */
    double w_bar[3];        /* noise estimate L e_m */
    double u, u_bar, u_trk, u_d;  /* command and its parts, V */
    double u_unsat;         /* command before saturation, V */
    double interval_s;      /* interval the current gains assume, s */
    int32_t n_updates, n_lost;
} emc_controller;

/* The defaults of emc_fmu/constants.py (Table I of the paper, motor constants from Eq. (4)). */
void emc_default_params(emc_params *p);

/* CORE_OK, or the first bad parameter in *why (checked in the order of EMCParams). */
core_code emc_check_params(const emc_params *p, core_problem *why);

/* Check p and start the controller with omega_m = omega_m0, y_bar = y_bar0 (no sample yet). */
core_code emc_init(emc_controller *c, const emc_params *p, double omega_m0, double y_bar0,
                   core_problem *why);

/* Return to the state emc_init left (same parameters and initial values). */
void emc_reset(emc_controller *c, double omega_m0, double y_bar0);

/* The sample at t_s (s): measurement y (ignored unless y_valid), reference r. *u gets the
 * command (V) to hold until the next update. On failure nothing changes and c->problem says
 * why: non-finite t, r or y; t not after the previous update; the internal model diverged. */
core_code emc_update(emc_controller *c, double t_s, double y, double r, int y_valid, double *u);

/* +1 / -1 when the last command was clipped at +/- supply_v, else 0. */
int emc_saturated(const emc_controller *c);

#endif
