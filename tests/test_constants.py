"""The motor constants derived in DESIGN.md §3 reproduce the paper's Eq. (4)."""

import math

import numpy as np
import pytest

from emc_fmu import constants as c


def test_derived_constants_are_those_of_the_design_notes():
    assert c.TAU_M_S == pytest.approx(0.03605, abs=5e-5)
    assert c.TAU_A_S == pytest.approx(0.00251, abs=5e-6)
    assert c.K_V == pytest.approx(1.4067, abs=5e-5)


def test_derived_constants_reproduce_eq4_coefficients():
    beta0, alpha0, alpha1 = c.motor_tf_coefficients(c.TAU_M_S, c.TAU_A_S, c.K_V, 0.01)
    assert round(beta0, 4) == 0.1313
    assert round(alpha0, 4) == -0.1471
    assert round(alpha1, 4) == -0.4835


def test_derived_constants_reproduce_eq4_poles():
    _, alpha0, alpha1 = c.motor_tf_coefficients(c.TAU_M_S, c.TAU_A_S, c.K_V, 0.01)
    poles = sorted(np.roots([1.0, alpha1, alpha0]).real, reverse=True)
    assert round(poles[0], 3) == 0.695
    assert round(poles[1], 3) == -0.212
    assert all(abs(p) < 1 for p in poles)


def test_design_identities_hold():
    t = 0.01
    beta0, alpha0, alpha1 = c.motor_tf_coefficients(c.TAU_M_S, c.TAU_A_S, c.K_V, t)
    assert 1 + alpha1 + alpha0 == pytest.approx(2 * t * t / (c.TAU_M_S * t + 2 * c.TAU_M_S * c.TAU_A_S))
    assert 2 * beta0 / (1 + alpha1 + alpha0) == pytest.approx(1 / c.K_V)


def test_inversion_round_trips_for_other_constants():
    got = c.motor_constants_from_tf(*c.motor_tf_coefficients(0.05, 0.004, 0.8, 0.02), 0.02)
    assert got == pytest.approx((0.05, 0.004, 0.8), rel=1e-12)


def test_encoder_resolution_is_the_papers():
    assert c.ENCODER_RESOLUTION_RAD_S == pytest.approx(0.8726, abs=1e-4)  # paper truncates 0.87266
    assert c.ENCODER_RESOLUTION_RAD_S == pytest.approx(2 * math.pi / 7.2)
