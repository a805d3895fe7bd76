/* motor_core.h: the DC motor (armature + mechanics) with supply saturation, Coulomb friction,
 * load torque and a quadrature encoder, exact over any interval with the voltage held.
 *
 * The same model as emc_fmu/motor.py, operation for operation (closed-form flow of the linear
 * 2 x 2 system; friction zero crossings located by bisection on monotone pieces, stiction
 * followed to break-away in closed form; encoder counts floor(theta / (2 pi / N)), measured
 * speed = count difference over the time since the previous sample, plus Gaussian noise from
 * a generator that draws exactly what Python's random.Random(seed).gauss draws).
 *
 * C99; no heap, no I/O, no global state; <math.h> only.
 */
#ifndef EMC_MOTOR_CORE_H
#define EMC_MOTOR_CORE_H

#include <stdint.h>

#include "core_problem.h"
#include "pyrandom.h"

#define MOTOR_MAX_SEGMENTS 10000    /* stick/slip events allowed in one step */

typedef struct {
    double tau_m_s;          /* mechanical time constant, s */
    double tau_a_s;          /* armature time constant, s */
    double k_v;              /* back-EMF (= torque) constant, V/(rad/s) */
    double inertia_kgm2;     /* inertia at the shaft, kg m^2 */
    double supply_v;         /* voltage limit, V */
    double coulomb_nm;       /* Coulomb friction torque, N m (0: none) */
    int32_t counts_per_rev;  /* encoder counts per revolution (>= 1) */
    double noise_std_rad_s;  /* standard deviation of the speed-measurement noise, rad/s */
    int32_t seed;            /* seed of the noise generator */
} motor_params;

typedef struct {
    motor_params p;
    core_problem problem;
    /* the linear flow, from the parameters (see _LinearFlow in motor.py) */
    double r_ohm, a12, a21, a22, sigma, det, delta2, delta;
    /* state */
    double omega, current, theta, voltage, time_s;
    /* encoder */
    double step_rad;
    int64_t counts_last;
    double elapsed_s, omega_meas;
    py_random rng;
    /* initial values, for motor_reset */
    double omega0, theta0;
} motor;

void motor_default_params(motor_params *p);
/* CORE_OK, or the first bad parameter in *why (checked in the order of MotorParams). */
core_code motor_check_params(const motor_params *p, core_problem *why);
/* Check p and start at rest (speed omega0, angle theta0), encoder armed. */
core_code motor_init(motor *m, const motor_params *p, double omega0, double theta0,
                     core_problem *why);
/* Back to the state motor_init left. */
void motor_reset(motor *m);
/* Advance h seconds with voltage (clipped to the supply) and load torque held; read the
 * encoder at the end when sample is non-zero. On failure m->problem says why (non-finite or
 * non-positive h, non-finite V or load_torque: nothing changed; too many friction events). */
core_code motor_step(motor *m, double h, double voltage, double load_torque, int sample);
/* Encoder count at the present angle. */
int64_t motor_counts(const motor *m);
/* Armature resistance R = tau_m k_v^2 / J (ohm) and inductance L = tau_a R (H). */
double motor_resistance(const motor_params *p);
double motor_inductance(const motor_params *p);

#endif
