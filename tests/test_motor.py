"""DC motor plant: exact over any interval, saturation, friction, load, encoder."""

import math
import random

import numpy as np
import pytest

from emc_fmu import DCMotor, MotorParams
from emc_fmu import constants as c
from emc_fmu.errors import InputError, ModelError, ParameterError, TimingError

from .linalg import zoh


def continuous_matrices(p: MotorParams):
    """States [omega, i, theta]; inputs [V, T_load]; the model of the motor docstring."""
    r, l, j, k = p.resistance_ohm, p.inductance_h, p.inertia_kgm2, p.k_v
    a = np.array([[0.0, k / j, 0.0], [-k / l, -r / l, 0.0], [1.0, 0.0, 0.0]])
    b = np.array([[0.0, -1.0 / j], [1.0 / l, 0.0], [0.0, 0.0]])
    return a, b


def state(m):
    return np.array([m.omega, m.current, m.theta])


PARAM_SETS = {
    "paper": MotorParams(),
    "underdamped": MotorParams(tau_m_s=0.004, tau_a_s=0.005),
    "near-critical": MotorParams(tau_m_s=0.01, tau_a_s=0.0025),
}


@pytest.mark.parametrize("name", PARAM_SETS)
@pytest.mark.parametrize("h", [1e-6, 1e-3, 0.01, 0.3, 2.0])
def test_step_is_the_exact_zoh_solution(name, h):
    p = PARAM_SETS[name]
    m = DCMotor(p)
    m.step(0.013, 7.0, 0.05)              # a non-trivial initial state
    x0 = state(m)
    m.step(h, -3.0, 0.1)
    phi, gamma = zoh(*continuous_matrices(p), h)
    want = phi @ x0 + gamma @ np.array([-3.0, 0.1])
    np.testing.assert_allclose(state(m), want, rtol=1e-9, atol=1e-12)


def random_partition(total, n, rng):
    cuts = sorted(rng.uniform(0, total) for _ in range(n - 1))
    pieces = np.diff([0.0, *cuts, total])
    return [float(x) for x in pieces if x > 0]


@pytest.mark.parametrize("params", [MotorParams(), MotorParams(coulomb_nm=0.4)],
                         ids=["frictionless", "coulomb"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_interval_equals_many_small_ones(params, seed):
    rng = random.Random(seed)
    h = 0.37
    schedule = [(0.05, 9.0, 0.0), (h, -6.0, 0.2), (0.2, 0.5, 0.0), (0.6, 0.0, 0.1)]
    one, many = DCMotor(params), DCMotor(params)
    for length, volts, load in schedule:
        one.step(length, volts, load)
        for piece in random_partition(length, 1 + rng.randrange(60), rng):
            many.step(piece, volts, load)
        np.testing.assert_allclose(state(many), state(one), rtol=1e-10, atol=1e-10)


def test_steady_state_speed_and_current():
    p = MotorParams()
    m = DCMotor(p)
    m.step(3.0, 8.0, 0.2)
    assert m.omega == pytest.approx(8.0 / p.k_v - p.resistance_ohm * 0.2 / p.k_v ** 2, rel=1e-9)
    assert m.current == pytest.approx(0.2 / p.k_v, rel=1e-9)
    assert p.resistance_ohm == pytest.approx(c.TAU_M_S * c.K_V ** 2 / c.INERTIA_KGM2)


def test_supply_saturation():
    m = DCMotor(MotorParams(supply_v=12.0))
    m.step(2.0, 100.0)
    assert m.voltage == 12.0
    assert m.omega == pytest.approx(12.0 / c.K_V, rel=1e-9)
    m.step(2.0, -1e9)
    assert m.voltage == -12.0
    assert m.omega == pytest.approx(-12.0 / c.K_V, rel=1e-9)


def test_second_order_response_matches_papers_transfer_function_poles():
    """Two time constants: from the characteristic tau_m tau_a s^2 + tau_m s + 1."""
    p = MotorParams()
    s = np.roots([p.tau_m_s * p.tau_a_s, p.tau_m_s, 1.0])
    a, _ = continuous_matrices(p)
    np.testing.assert_allclose(sorted(np.linalg.eigvals(a[:2, :2]).real), sorted(s.real), rtol=1e-9)


def test_coulomb_friction_holds_a_weakly_driven_motor():
    p = MotorParams(coulomb_nm=0.5)
    m = DCMotor(p)
    v_hold = 0.9 * 0.5 * p.resistance_ohm / p.k_v       # stall torque below the friction
    m.step(1.0, v_hold)
    assert m.omega == 0.0 and m.theta == 0.0
    assert m.current == pytest.approx(v_hold / p.resistance_ohm, rel=1e-9)


def test_coulomb_friction_break_away_and_stop():
    p = MotorParams(coulomb_nm=0.5)
    m = DCMotor(p)
    m.step(1.0, 8.0)
    assert m.omega == pytest.approx(8.0 / p.k_v - p.resistance_ohm * 0.5 / p.k_v ** 2, rel=1e-9)
    speeds = []
    for _ in range(100):
        m.step(0.005, 0.0)
        speeds.append(m.omega)
    assert min(speeds) >= 0.0            # friction stops the motor, never reverses it
    assert speeds[-1] == 0.0
    theta = m.theta
    m.step(1.0, 0.0)
    assert m.theta == theta


def test_load_larger_than_friction_drives_a_motor_backwards():
    p = MotorParams(coulomb_nm=0.2)
    m = DCMotor(p)
    m.step(2.0, 0.0, 0.5)
    assert m.omega == pytest.approx(-p.resistance_ohm * (0.5 - 0.2) / p.k_v ** 2, rel=1e-9)


def test_encoder_quantises_the_average_speed():
    p = MotorParams()
    m = DCMotor(p)
    m.step(1.0, 6.0 * p.k_v)
    step = 2 * math.pi / p.counts_per_rev
    for h in (0.01, 0.017, 0.03):
        theta0 = m.theta
        m.step(h, 6.0 * p.k_v)
        average = (m.theta - theta0) / h
        assert abs(m.omega_meas - average) < step / h
        counts = m.omega_meas * h / step
        assert counts == pytest.approx(round(counts), abs=1e-9)
    assert step / 0.01 == pytest.approx(c.ENCODER_RESOLUTION_RAD_S)


def test_encoder_without_sample_holds_and_then_spans_the_whole_window():
    p = MotorParams()
    m = DCMotor(p)
    m.step(1.0, 6.0 * p.k_v)
    held = m.omega_meas
    n0 = m.counts
    m.step(0.004, 6.0 * p.k_v, sample=False)
    assert m.omega_meas == held
    m.step(0.016, 6.0 * p.k_v)
    assert m.omega_meas == pytest.approx((m.counts - n0) * p.encoder_step_rad / 0.020)


def test_measurement_noise_is_seeded():
    def run(seed):
        m = DCMotor(MotorParams(noise_std_rad_s=0.1, seed=seed))
        out = []
        for _ in range(400):
            m.step(0.01, 8.0)
            out.append(m.omega_meas)
        return np.array(out)

    a, b, other = run(5), run(5), run(6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, other)
    noiseless = DCMotor()
    ref = []
    for _ in range(400):
        noiseless.step(0.01, 8.0)
        ref.append(noiseless.omega_meas)
    assert np.std(a - np.array(ref)) == pytest.approx(0.1, rel=0.15)


def test_reset_returns_to_the_initial_state():
    m = DCMotor(MotorParams(noise_std_rad_s=0.1))
    m.step(0.5, 8.0)
    first = m.omega_meas
    m.reset()
    assert (m.omega, m.current, m.theta, m.omega_meas) == (0.0, 0.0, 0.0, 0.0)
    m.step(0.5, 8.0)
    assert m.omega_meas == first


@pytest.mark.parametrize("h", [1e-6, 10.0])
def test_extreme_intervals_stay_finite(h):
    m = DCMotor(MotorParams(coulomb_nm=0.1))
    for v in (12.0, -12.0, 0.0):
        m.step(h, v, 0.05)
        assert all(math.isfinite(x) for x in (m.omega, m.current, m.theta, m.omega_meas))


@pytest.mark.parametrize("args, error, word", [
    ((0.0, 1.0), TimingError, "h = 0.0"),
    ((-0.01, 1.0), TimingError, "h = -0.01"),
    ((float("nan"), 1.0), TimingError, "h = nan"),
    ((float("inf"), 1.0), TimingError, "h = inf"),
    ((0.01, float("nan")), InputError, "V = nan"),
    ((0.01, 1.0, float("inf")), InputError, "load_torque = inf"),
])
def test_bad_step_arguments_are_named(args, error, word):
    m = DCMotor()
    with pytest.raises(error, match=word):
        m.step(*args)
    assert m.omega == 0.0                   # nothing half-done


@pytest.mark.parametrize("kwargs, word", [
    (dict(tau_m_s=0.0), "tau_m = 0.0"), (dict(tau_a_s=-1e-3), "tau_a"),
    (dict(k_v=float("nan")), "k_v"), (dict(inertia_kgm2=0.0), "inertia"),
    (dict(supply_v=-12.0), "supply_v"), (dict(coulomb_nm=-0.1), "coulomb"),
    (dict(counts_per_rev=0), "counts_per_rev"), (dict(counts_per_rev=720.5), "counts_per_rev"),
    (dict(noise_std_rad_s=-1.0), "noise_std"), (dict(seed=1.5), "seed"),
])
def test_bad_parameters_are_named(kwargs, word):
    with pytest.raises(ParameterError, match=word):
        MotorParams(**kwargs)


def test_errors_derive_from_value_error():
    assert issubclass(ModelError, ValueError)
