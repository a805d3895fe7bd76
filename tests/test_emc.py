"""EMC controller in closed loop with the DC motor, without any FMU."""

import math

import numpy as np
import pytest

from cosim.plain import closed_loop
from cosim.reference import PAPER_PROFILE, StepReference
from cosim.timing import UniformTiming
from emc_fmu import DCMotor, EMCController, EMCParams, MotorParams
from emc_fmu import constants as c
from emc_fmu.discretize import EULER, EXACT
from emc_fmu.errors import InputError, ModelError, ParameterError, TimingError


def run(params=EMCParams(), *, seed=1, duration=10.0, reference=PAPER_PROFILE, t_max=0.03,
        motor=MotorParams(), **kwargs):
    times = UniformTiming(0.01, t_max, seed=seed).points(duration)
    return closed_loop(EMCController(params), DCMotor(motor), times, reference, **kwargs)


def steady(out):
    """Samples away from the transients of the 6 -> -4 rad/s profile."""
    t = out["t"]
    return ((t > 3.0) & (t < 5.0)) | (t > 8.0)


@pytest.mark.parametrize("method", [EULER, EXACT])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_tracks_the_paper_profile_with_model_error_within_the_encoder_resolution(method, seed):
    out = run(EMCParams(discretization=method), seed=seed)
    ss = steady(out)
    assert np.max(np.abs(out["e_m"][ss])) < c.ENCODER_RESOLUTION_RAD_S
    assert np.sqrt(np.mean((out["omega"][ss] - out["y_bar"][ss]) ** 2)) < 0.1
    assert out["y_bar"][(out["t"] > 4.0) & (out["t"] < 5.0)] == pytest.approx(6.0, abs=0.1)
    assert out["y_bar"][out["t"] > 9.0] == pytest.approx(-4.0, abs=0.1)


def test_reference_dynamics_is_first_order_with_mu_r():
    out = run()
    t = out["t"]
    k = np.searchsorted(t, 0.39)              # about one time constant 1/|mu_R|
    assert out["y_bar"][k] == pytest.approx(6.0 * (1 - math.exp(c.MU_R * t[k])), rel=1e-9)


@pytest.mark.parametrize("method", [EULER, EXACT])
def test_rejects_a_step_load_torque(method):
    load, p = 0.2, MotorParams()
    out = run(EMCParams(discretization=method), seed=4, duration=8.0,
              reference=StepReference(((0.0, 6.0),)), load_torque=lambda t: load if t >= 4.0 else 0.0)
    t = out["t"]
    after = t > 6.0
    assert np.mean(out["x_d1"][after]) == pytest.approx(-load / p.inertia_kgm2, rel=0.1)
    assert np.mean(out["omega"][after]) == pytest.approx(6.0, abs=0.05)
    # the disturbance term carries the load, not the tracking feedback
    extra_volts = load * p.resistance_ohm / p.k_v
    assert np.mean(-out["u_d"][after]) == pytest.approx(extra_volts, rel=0.1)
    assert abs(np.mean(out["u_trk"][after])) < 0.1 * extra_volts


def test_without_disturbance_rejection_the_tracking_integral_takes_the_load():
    load = 0.2
    out = run(EMCParams(disturbance_rejection=False), seed=4, duration=8.0,
              reference=StepReference(((0.0, 6.0),)), load_torque=lambda t: load if t >= 2.0 else 0.0)
    after = out["t"] > 6.0
    assert np.all(out["u_d"] == 0.0)
    assert np.mean(out["omega"][after]) == pytest.approx(6.0, abs=0.1)
    assert np.mean(out["u_trk"][after]) > 0.5


def test_lost_measurements_run_the_model_open_loop():
    times = UniformTiming(0.01, 0.03, seed=5).points(6.0)
    valid = ~((times[:-1] >= 3.0) & (times[:-1] < 4.0))          # one second of outage
    ctrl = EMCController()
    out = closed_loop(ctrl, DCMotor(), times, StepReference(((0.0, 6.0),)), measurement_valid=valid)
    outage = ~out["valid"]
    assert ctrl.n_lost == int(np.sum(outage)) > 30
    assert np.all(out["e_m"][outage] == 0.0)
    # the frozen disturbance estimate (x_d2 integrating into x_d1) makes the model drift a
    # little over a one-second outage; the speed stays close and recovers afterwards
    assert np.max(np.abs(out["omega"][outage] - 6.0)) < 0.6
    assert np.max(np.abs(out["y_m"][outage] - out["omega"][outage])) < 0.6
    assert np.all(np.isfinite(out["u"]))
    assert np.mean(np.abs(out["omega"][out["t"] > 5.0] - 6.0)) < 0.1


def test_saturation_does_not_wind_up():
    ref = StepReference(((0.0, 20.0), (3.0, 4.0)))     # 20 rad/s needs 28 V: far beyond 12 V
    out = run(EMCParams(supply_v=12.0), duration=6.0, reference=ref, motor=MotorParams(supply_v=12.0))
    t = out["t"]
    assert np.max(np.abs(out["u"])) == pytest.approx(12.0)
    saturated_until = t[np.nonzero(np.abs(out["u"]) >= 12.0)[0][-1]]
    assert saturated_until < 3.6                       # leaves saturation soon after the drop
    late = t > 5.5
    assert np.mean(out["omega"][late]) == pytest.approx(out["y_bar"][late].mean(), abs=0.1)


def test_causal_command_does_not_depend_on_the_coming_interval():
    a = UniformTiming(0.01, 0.03, seed=7).points(1.0)
    b = a.copy()
    b[30:] = a[30] + np.cumsum(np.r_[0.0, np.full(len(a) - 31, 0.1)])   # same past, other future
    ua = closed_loop(EMCController(), DCMotor(), a, StepReference(((0.0, 6.0),)))["u"]
    ub = closed_loop(EMCController(), DCMotor(), b, StepReference(((0.0, 6.0),)))["u"]
    np.testing.assert_array_equal(ua[:31], ub[:31])
    assert not np.array_equal(ua[31:40], ub[31:40])


def test_gains_are_rescheduled_from_the_elapsed_interval():
    ctrl = EMCController()
    ctrl.update(0.0, 0.0, 6.0)
    assert ctrl.interval_s == 0.02                     # ts_initial_s
    ctrl.update(0.013, 0.0, 6.0)
    assert ctrl.interval_s == pytest.approx(0.013)
    g1, g2 = ctrl.gains(0.01), ctrl.gains(0.03)
    assert g1.k_p != g2.k_p and g1.observer != g2.observer


def test_lost_packet_may_carry_a_nan_that_is_ignored():
    ctrl = EMCController()
    ctrl.update(0.0, 0.0, 6.0)
    u = ctrl.update(0.02, float("nan"), 6.0, y_valid=False)
    assert math.isfinite(u)


def test_reset_returns_to_the_initial_state():
    ctrl = EMCController()
    first = [ctrl.update(k * 0.02, 0.1 * k, 6.0) for k in range(10)]
    ctrl.reset()
    again = [ctrl.update(k * 0.02, 0.1 * k, 6.0) for k in range(10)]
    assert first == again


@pytest.mark.parametrize("call, error, word", [
    (lambda c: c.update(0.02, float("nan"), 6.0), InputError, "y = nan"),
    (lambda c: c.update(0.02, 0.0, float("inf")), InputError, "r = inf"),
    (lambda c: c.update(0.0, 0.0, 6.0), TimingError, "elapsed interval 0.0"),
    (lambda c: c.update(-0.01, 0.0, 6.0), TimingError, "t = -0.01"),
    (lambda c: c.update(float("nan"), 0.0, 6.0), TimingError, "t = nan"),
])
def test_bad_inputs_are_named_and_change_nothing(call, error, word):
    ctrl = EMCController()
    ctrl.update(0.0, 0.0, 6.0)
    before = (ctrl.omega_m, ctrl.x_d1, ctrl.v, ctrl.u, ctrl.t_last)
    with pytest.raises(error, match=word):
        call(ctrl)
    assert (ctrl.omega_m, ctrl.x_d1, ctrl.v, ctrl.u, ctrl.t_last) == before


@pytest.mark.parametrize("kwargs, word", [
    (dict(tau_m_s=0.0), "tau_m = 0.0"), (dict(tau_m_s=-0.036), "tau_m"),
    (dict(k_v=0.0), "k_v"), (dict(supply_v=float("nan")), "supply_v"),
    (dict(mu_r=2.5647), "mu_R = 2.5647"), (dict(mu_k=(-2.0, 0.0)), r"mu_K\[1\]"),
    (dict(mu_n=(-14.0, -14.0)), "three eigenvalues"), (dict(mu_n=(-14.0, -14.0, float("nan"))), "mu_N"),
    (dict(discretization="tustin"), "discretization"), (dict(ts_initial_s=0.0), "ts_initial"),
])
def test_bad_parameters_are_named(kwargs, word):
    with pytest.raises((ParameterError, TimingError), match=word):
        EMCParams(**kwargs)


def test_a_diverged_internal_model_is_a_clear_error_not_nan():
    ctrl = EMCController()
    ctrl.update(0.0, 0.0, 6.0)
    ctrl.omega_m = 1e308                         # as after many unstable Euler steps
    ctrl.u = 12.0
    with pytest.raises(ModelError, match=r"internal model diverged: omega_m = -?inf.*forward Euler is unstable"):
        ctrl.update(10.0, 0.0, 6.0)
    assert ctrl.omega_m == 1e308 and ctrl.t_last == 0.0          # nothing changed
