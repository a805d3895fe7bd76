"""Values taken from the paper and values derived from it (DESIGN.md §2-§3).

The motor constants are not printed in the paper; they are solved here from the
discrete transfer function of its Eq. (4) at T = 0.01 s, so that the defaults
reproduce beta0, alpha0, alpha1 exactly (rounded constants such as tau_m = 0.03605 s
would give alpha0 = -0.1469 instead of the printed -0.1471).
"""

from __future__ import annotations

import math
from typing import NamedTuple

# Eq. (4) of the paper: W_M(z) = beta0 (z + 1) / (z^2 + alpha1 z + alpha0) at T = 0.01 s.
PAPER_TF_SAMPLE_S = 0.01
PAPER_BETA0 = 0.1313
PAPER_ALPHA0 = -0.1471
PAPER_ALPHA1 = -0.4835
PAPER_POLES = (0.695, -0.212)

# Table I of the paper (continuous-time eigenvalues, rad/s; PI gains).
MU_R = -2.5647
MU_K = (-2.5647, -2.5647)
MU_N = (-14.3842, -14.3842, -14.3839)
PI_KP = 1.35   # V/(rad/s)
PI_KI = 11.25  # V/rad

# Timing of the experiments (s).
TS_NOMINAL_RANGE_S = (0.01, 0.03)
TS_EMC_VS_PI_RANGE_S = (0.01, 0.15)
TS_CRITICAL_MAX_S = (0.05, 0.10, 0.15, 0.20)

# Encoder: 720 counts per revolution read every 10 ms gives 0.8726 rad/s.
ENCODER_COUNTS_PER_REV = 720
ENCODER_RESOLUTION_RAD_S = 2.0 * math.pi / (ENCODER_COUNTS_PER_REV * 0.01)

# Headline result of the paper (section 3.3), rad/s.
PAPER_RMSE_EMC = 0.40594
PAPER_RMSE_PI = 0.88376


class MotorConstants(NamedTuple):
    """DC-motor constants: tau_m (s), tau_a (s), k_v (V/(rad/s))."""

    tau_m_s: float
    tau_a_s: float
    k_v: float


def motor_tf_coefficients(tau_m_s: float, tau_a_s: float, k_v: float, t_s: float):
    """beta0, alpha0, alpha1 of the paper's Eq. (4) for the given constants and sample time."""
    d = tau_m_s * t_s + 2.0 * tau_m_s * tau_a_s
    beta0 = t_s * t_s / (k_v * d)
    alpha0 = (t_s * t_s - tau_m_s * t_s + 2.0 * tau_m_s * tau_a_s) / d
    alpha1 = (t_s * t_s - 4.0 * tau_m_s * tau_a_s) / d
    return beta0, alpha0, alpha1


def motor_constants_from_tf(beta0: float, alpha0: float, alpha1: float, t_s: float) -> MotorConstants:
    """Invert Eq. (4): the (tau_m, tau_a, k_v) that give beta0, alpha0, alpha1 at ``t_s``.

    Uses 1 + alpha1 + alpha0 = 2 T^2 / D with D = tau_m T + 2 tau_m tau_a,
    alpha1 D = T^2 - 4 tau_m tau_a and beta0 D k_v = T^2.
    """
    d = 2.0 * t_s * t_s / (1.0 + alpha1 + alpha0)
    tm_ta = (t_s * t_s - alpha1 * d) / 4.0
    tau_m = (d - 2.0 * tm_ta) / t_s
    return MotorConstants(tau_m, tm_ta / tau_m, t_s * t_s / (beta0 * d))


PAPER_MOTOR = motor_constants_from_tf(PAPER_BETA0, PAPER_ALPHA0, PAPER_ALPHA1, PAPER_TF_SAMPLE_S)
TAU_M_S = PAPER_MOTOR.tau_m_s   # ~0.03605 s, mechanical time constant
TAU_A_S = PAPER_MOTOR.tau_a_s   # ~0.00251 s, armature (electrical) time constant
K_V = PAPER_MOTOR.k_v           # ~1.4067 V/(rad/s), back-EMF constant at the wheel

# Not in the paper: documented defaults of this project.
SUPPLY_V = 12.0          # supply voltage limit, V (6 rad/s needs 8.44 V in steady state)
INERTIA_KGM2 = 0.01      # inertia at the wheel shaft, kg m^2 (gives R = tau_m k_v^2 / J = 7.1 ohm)
WHEEL_RADIUS_M = 0.033   # differential-drive robot wheel radius, m
TRACK_M = 0.16           # distance between the wheels, m
