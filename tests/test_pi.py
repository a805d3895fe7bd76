"""PI baseline: real elapsed interval, anti-windup, lost measurements."""

import pytest

from emc_fmu import PIController, PIParams
from emc_fmu import constants as c
from emc_fmu.errors import InputError, ParameterError, TimingError


def test_defaults_are_table_one():
    assert (PIParams().kp, PIParams().ki) == (1.35, 11.25) == (c.PI_KP, c.PI_KI)


def test_proportional_only():
    pi = PIController(PIParams(kp=2.0, ki=0.0))
    assert pi.update(0.0, 1.0, 3.0) == pytest.approx(4.0)
    assert pi.update(0.5, 2.0, 3.0) == pytest.approx(2.0)


def test_integral_uses_the_real_elapsed_interval():
    pi = PIController(PIParams(kp=0.0, ki=10.0))
    assert pi.update(0.0, 0.0, 0.1) == 0.0                       # no interval yet
    assert pi.update(0.013, 0.0, 0.1) == pytest.approx(10.0 * 0.013 * 0.1)
    assert pi.update(0.113, 0.0, 0.1) == pytest.approx(10.0 * 0.113 * 0.1)


def test_output_is_saturated_and_the_integral_does_not_wind_up():
    pi = PIController(PIParams(kp=1.0, ki=10.0, supply_v=5.0))
    for k in range(200):
        u = pi.update(0.01 * k, 0.0, 20.0)
    assert u == 5.0
    assert pi.u_i <= 5.0
    # the error changes sign: the command leaves the limit at once
    assert pi.update(2.0, 30.0, 20.0) < 0.0


def test_lost_measurement_reuses_the_last_one_received():
    a, b = PIController(), PIController()
    a.update(0.0, 2.0, 6.0)
    b.update(0.0, 2.0, 6.0)
    ua = a.update(0.02, 123.0, 6.0, y_valid=False)
    ub = b.update(0.02, 2.0, 6.0)
    assert ua == ub and a.n_lost == 1


def test_reset():
    pi = PIController()
    first = [pi.update(0.02 * k, 0.5 * k, 6.0) for k in range(5)]
    pi.reset()
    assert [pi.update(0.02 * k, 0.5 * k, 6.0) for k in range(5)] == first


@pytest.mark.parametrize("call, error, word", [
    (lambda p: p.update(0.02, float("nan"), 6.0), InputError, "y = nan"),
    (lambda p: p.update(0.02, 0.0, float("-inf")), InputError, "r = -inf"),
    (lambda p: p.update(0.0, 0.0, 6.0), TimingError, "elapsed interval"),
])
def test_bad_inputs_are_named(call, error, word):
    pi = PIController()
    pi.update(0.0, 0.0, 6.0)
    with pytest.raises(error, match=word):
        call(pi)


@pytest.mark.parametrize("kwargs, word", [
    (dict(kp=-1.0), "Kp"), (dict(ki=float("nan")), "Ki"), (dict(supply_v=0.0), "supply_v"),
])
def test_bad_parameters_are_named(kwargs, word):
    with pytest.raises(ParameterError, match=word):
        PIParams(**kwargs)


def test_an_update_refused_for_its_time_changes_nothing():
    """Regression: the measurement used to be stored (or the loss counted) before the time
    check, so the next command used the refused sample."""
    pi = PIController()
    pi.update(0.0, 1.0, 6.0)
    before = dict(vars(pi))
    for y, valid in ((5.0, True), (0.0, False)):
        with pytest.raises(TimingError, match="expected a time after the previous update"):
            pi.update(0.0, y, 6.0, y_valid=valid)
        assert vars(pi) == before
    twin = PIController()
    twin.update(0.0, 1.0, 6.0)
    assert pi.update(0.01, 1.0, 6.0, y_valid=False) == twin.update(0.01, 1.0, 6.0, y_valid=False)
    assert pi.n_lost == twin.n_lost == 1
