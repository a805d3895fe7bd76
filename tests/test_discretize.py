"""Closed-form pole placement: every sub-loop has exactly the eigenvalues exp(mu Ts)."""

import math

import numpy as np
import pytest

from emc_fmu import constants as c
from emc_fmu.discretize import (
    EULER,
    EXACT,
    disturbance_gain,
    internal_model,
    noise_gain,
    observer_gain,
    reference_gains,
    tracking_pi_gains,
)
from emc_fmu.errors import ParameterError, TimingError

from .linalg import desired_poly, zoh

TS_GRID = np.concatenate([np.linspace(0.005, 0.05, 10), np.linspace(0.06, 0.3, 9)])
METHODS = (EULER, EXACT)


def model(ts, method):
    return internal_model(float(ts), c.TAU_M_S, c.K_V, method)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("ts", TS_GRID)
def test_noise_estimator_has_the_designed_eigenvalues(ts, method):
    m = model(ts, method)
    a = np.array(m.state_matrix())
    k = np.array(observer_gain(m, c.MU_N))
    closed = a - np.outer(k, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(np.poly(closed), desired_poly(c.MU_N, ts), atol=1e-9, rtol=0)
    assert max(abs(np.linalg.eigvals(closed))) < 1.0


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("ts", TS_GRID)
def test_noise_gain_is_k_over_ts_with_g_equal_ts_identity(ts, method):
    m = model(ts, method)
    g = ts * np.eye(3)
    np.testing.assert_allclose(g @ np.array(noise_gain(m, c.MU_N)), observer_gain(m, c.MU_N), rtol=1e-12)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("ts", TS_GRID)
def test_reference_dynamics_has_the_designed_eigenvalue_and_unit_gain(ts, method):
    m = model(ts, method)
    k_r, n_r = reference_gains(m, c.MU_R)
    a_r = m.a - m.b * k_r
    assert np.poly([[a_r]]) == pytest.approx(desired_poly([c.MU_R], ts), abs=1e-9)
    assert abs(a_r) < 1.0
    assert m.b * n_r / (1.0 - a_r) == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("ts", TS_GRID)
def test_pi_on_tracking_error_has_the_designed_eigenvalues(ts, method):
    m = model(ts, method)
    k_p, k_i = tracking_pi_gains(m, c.MU_K)
    # states [e_bar, v]: e(k+1) = a e - b (k_p e + v), v(k+1) = v + k_i e
    closed = np.array([[m.a - m.b * k_p, -m.b], [k_i, 1.0]])
    np.testing.assert_allclose(np.poly(closed), desired_poly(c.MU_K, ts), atol=1e-9, rtol=0)
    assert max(abs(np.linalg.eigvals(closed))) < 1.0


@pytest.mark.parametrize("ts", TS_GRID)
def test_exact_model_is_the_zero_order_hold_of_the_design_model(ts):
    tau, k_v = c.TAU_M_S, c.K_V
    a_cont = np.array([[-1 / tau, 1, 0], [0, 0, 1], [0, 0, 0]])
    b_cont = np.array([[1 / (tau * k_v)], [0], [0]])
    phi, gamma = zoh(a_cont, b_cont, ts)
    m = model(ts, EXACT)
    np.testing.assert_allclose(m.state_matrix(), phi, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(m.input_vector(), gamma[:, 0], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("ts", TS_GRID)
def test_euler_model_is_the_forward_euler_of_the_design_model(ts):
    tau, k_v = c.TAU_M_S, c.K_V
    a_cont = np.array([[-1 / tau, 1, 0], [0, 0, 1], [0, 0, 0]])
    m = model(ts, EULER)
    np.testing.assert_allclose(m.state_matrix(), np.eye(3) + ts * a_cont, rtol=1e-14)
    assert m.input_vector() == pytest.approx([ts / (tau * k_v), 0, 0], rel=1e-14)


@pytest.mark.parametrize("method", METHODS)
def test_disturbance_gain_cancels_the_disturbance_channel(method):
    m = model(0.02, method)
    m1, m2 = disturbance_gain(m)
    assert m.b * m1 == pytest.approx(m.h1, rel=1e-14)
    assert m.b * m2 == pytest.approx(m.h2, rel=1e-14)
    assert m1 == pytest.approx(c.TAU_M_S * c.K_V, rel=1e-12)   # same in both discretisations


def test_exact_model_is_accurate_for_microsecond_intervals():
    m = model(1e-6, EXACT)
    x = 1e-6 / c.TAU_M_S
    assert m.h2 == pytest.approx(c.TAU_M_S ** 2 * (x * x / 2 - x ** 3 / 6), rel=1e-9)
    assert m.b == pytest.approx((1 - math.exp(-x)) / c.K_V, rel=1e-12)
    k = observer_gain(m, c.MU_N)
    assert all(math.isfinite(v) for v in k)


@pytest.mark.parametrize("bad, error, word", [
    (dict(ts=0.0), TimingError, "Ts"),
    (dict(ts=-0.01), TimingError, "Ts"),
    (dict(ts=float("nan")), TimingError, "Ts"),
    (dict(ts=float("inf")), TimingError, "Ts"),
    (dict(tau=0.0), ParameterError, "tau_m"),
    (dict(tau=-1.0), ParameterError, "tau_m"),
    (dict(k_v=float("nan")), ParameterError, "k_v"),
    (dict(method="tustin"), ParameterError, "discretization"),
])
def test_bad_model_arguments_are_named(bad, error, word):
    args = dict(ts=0.01, tau=c.TAU_M_S, k_v=c.K_V, method=EULER)
    args.update(bad)
    with pytest.raises(error, match=word):
        internal_model(args["ts"], args["tau"], args["k_v"], args["method"])


def test_non_negative_eigenvalues_are_rejected():
    m = model(0.01, EULER)
    with pytest.raises(ParameterError, match=r"mu_N\[2\] = 0.0"):
        observer_gain(m, (-14.0, -14.0, 0.0))
    with pytest.raises(ParameterError, match="mu_R"):
        reference_gains(m, 2.5647)        # the paper's misprint: right half plane
    with pytest.raises(ParameterError, match="two eigenvalues"):
        tracking_pi_gains(m, (-2.0,))
