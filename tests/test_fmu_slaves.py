"""The FMU classes in Python (the first tier): mapping, master checks, state, errors."""

import math

import pytest

from emc_fmu import EMCController
from emc_fmu.fmi.interface import INTERFACES
from emc_fmu.fmi.slaves import SLAVES

VR = {name: {v.name: i for i, v in enumerate(t)} for name, t in INTERFACES.items()}


def make(name, **params):
    s = SLAVES[name](instance_name=f"test_{name}")
    vr = VR[name]
    for key, value in params.items():
        setter = {bool: s.set_boolean, int: s.set_integer}.get(type(value), s.set_real)
        setter([vr[key]], [value])
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s, vr


def messages(s):
    out = [m.msg for m in s.log_queue]
    s.log_queue.clear()
    return out


def test_emc_slave_is_the_plain_controller():
    s, vr = make("EMCController", exact_discretization=True)
    plain = EMCController(s.model.params)
    t = 0.0
    for k, h in enumerate([0.01, 0.027, 0.013, 0.15, 0.02]):
        s.set_real([vr["y"], vr["r"]], [0.5 * k, 6.0])
        assert s.do_step(t, h)
        assert s.get_real([vr["u"]])[0] == plain.update(t, 0.5 * k, 6.0)
        t += h
    assert s.model.params.discretization == "exact"


def test_controller_is_causal_its_output_does_not_depend_on_the_step_size():
    a, vr = make("EMCController")
    b, _ = make("EMCController")
    for s, h in ((a, 0.01), (b, 0.3)):
        s.set_real([vr["y"], vr["r"]], [1.0, 6.0])
        assert s.do_step(0.0, h)
    assert a.get_real(list(range(3, 12))) == b.get_real(list(range(3, 12)))


@pytest.mark.parametrize("t, h, word", [
    (0.0, 0.0, "communicationStepSize = 0.0: expected a finite step > 0"),
    (0.0, -0.01, "communicationStepSize = -0.01"),
    (0.0, math.nan, "communicationStepSize = nan"),
    (0.0, math.inf, "communicationStepSize = inf"),
    (0.5, 0.01, "expected currentCommunicationPoint = 0 (the start time) but was 0.5"),
])
def test_bad_master_calls_are_refused_and_named(t, h, word):
    s, _ = make("DCMotor")
    assert s.do_step(t, h) is False
    assert any(word in m for m in messages(s))
    assert s.do_step(0.0, 0.01) is True          # the refusal changed nothing


def test_step_must_start_where_the_previous_ended():
    s, _ = make("DCMotor")
    assert s.do_step(0.0, 0.01)
    assert not s.do_step(0.02, 0.01)
    assert any("expected currentCommunicationPoint = 0.01 (the end of the previous step) but was"
               " 0.02" in m for m in messages(s))
    assert s.do_step(0.01, 0.01)


@pytest.mark.parametrize("name, inputs, word", [
    ("DCMotor", {"V": math.nan}, "V = nan"),
    ("DCMotor", {"load_torque": math.inf}, "load_torque = inf"),
    ("EMCController", {"y": math.nan}, "y = nan"),
    ("EMCController", {"r": -math.inf}, "r = -inf"),
    ("PIController", {"y": math.inf}, "y = inf"),
    ("DiffDriveRobot", {"V_left": math.nan}, "V_left = nan"),
])
def test_non_finite_inputs_are_refused_and_named(name, inputs, word):
    s, vr = make(name)
    s.set_real([vr[k] for k in inputs], list(inputs.values()))
    assert s.do_step(0.0, 0.01) is False
    assert any(word in m for m in messages(s))
    outputs = s.get_real([i for i, v in enumerate(INTERFACES[name]) if v.causality == "output"
                          and v.type == "Real"])
    assert all(math.isfinite(x) for x in outputs)


def test_lost_measurement_may_carry_nan():
    s, vr = make("EMCController")
    s.set_real([vr["y"]], [math.nan])
    s.set_boolean([vr["y_valid"]], [False])
    assert s.do_step(0.0, 0.01)
    assert s.get_integer([vr["n_lost"]]) == [1]


@pytest.mark.parametrize("name, params, word", [
    ("EMCController", {"tau_m": 0.0}, "tau_m = 0.0"),
    ("EMCController", {"mu_N2": 1.0}, "mu_N[1] = 1.0"),
    ("PIController", {"Kp": -1.0}, "Kp = -1.0"),
    ("DCMotor", {"counts_per_rev": 0}, "counts_per_rev = 0"),
    ("DCMotor", {"supply_v": math.nan}, "supply_v = nan"),
    ("DiffDriveRobot", {"right.tau_a": -1.0}, "tau_a = -1.0"),
])
def test_parameters_out_of_range_fail_initialization_until_reset(name, params, word):
    s, _ = make(name, **params)
    assert any("parameter out of range" in m and word in m for m in messages(s))
    assert s.do_step(0.0, 0.01) is False
    assert any("refused: the instance failed earlier" in m for m in messages(s))


def test_fixed_parameters_and_outputs_cannot_be_set():
    s, vr = make("DCMotor")
    s.set_real([vr["tau_m"]], [1.0])
    assert any("the parameter is fixed and was set after initialization" in m for m in messages(s))
    assert not s.do_step(0.0, 0.01)
    t, vr = make("DCMotor")
    t.set_real([vr["omega"]], [3.0])
    assert any("omega is an output and cannot be set" in m for m in messages(t))


def test_state_is_everything_including_the_noise_generator():
    s, vr = make("DCMotor", noise_std=0.3)
    s.set_real([vr["V"]], [8.0])
    assert s.do_step(0.0, 0.02)
    state = s._get_fmu_state()
    first = []
    for k in range(1, 6):
        assert s.do_step(0.02 * k, 0.02)
        first.append(s.get_real([vr["omega_meas"], vr["theta"]]))
    s._set_fmu_state(state)
    again = []
    for k in range(1, 6):
        assert s.do_step(0.02 * k, 0.02)
        again.append(s.get_real([vr["omega_meas"], vr["theta"]]))
    assert again == first
    restored = s._fmu_state_from_bytes(s._fmu_state_to_bytes(state))
    s._set_fmu_state(restored)
    assert s.do_step(0.02, 0.02) and s.get_real([vr["omega_meas"], vr["theta"]]) == first[0]


def test_percent_signs_in_messages_are_escaped_for_the_printf_logger():
    s, _ = make("DCMotor")
    s._error("100% bad")
    assert messages(s) == ["test_DCMotor: 100%% bad"]
