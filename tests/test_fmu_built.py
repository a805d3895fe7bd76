"""The built FMUs of both kinds (pythonfmu and native C), driven through fmpy's FMU2Slave (the
second tier)."""

from __future__ import annotations

import contextlib
import math
import random
import zipfile
from xml.etree import ElementTree as ET

import pytest
from fmpy.validation import validate_fmu

from cosim.fmu import FMUError, FMUFile, Slave
from emc_fmu import DCMotor, DiffDriveRobot, EMCController, EMCParams, MotorParams, PIController
from emc_fmu.build import FMU_NAMES, build_info, is_stale, source_hash
from emc_fmu.fmi.interface import INTERFACES, OUTPUT


@contextlib.contextmanager
def running(fmus_dir, name, instance=None, **params):
    fmu = FMUFile(fmus_dir / f"{name}.fmu")
    slave = Slave(fmu, instance or name)
    try:
        slave.setup(0.0)
        slave.enter_initialization()
        if params:
            slave.set(params)
        slave.exit_initialization()
        yield slave
    finally:
        slave.free()
        fmu.close()


def irregular_steps(n, seed=0, lo=0.001, hi=0.2):
    rng = random.Random(seed)
    return [rng.uniform(lo, hi) for _ in range(n)]


@pytest.mark.parametrize("name", FMU_NAMES)
def test_validate_fmu_reports_no_problem(kind_fmus_dir, name):
    assert validate_fmu(str(kind_fmus_dir / f"{name}.fmu")) == []


@pytest.mark.parametrize("name", FMU_NAMES)
def test_model_description_is_complete(kind_fmus_dir, name):
    with zipfile.ZipFile(kind_fmus_dir / f"{name}.fmu") as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    assert root.get("modelName") == name
    for key in ("author", "version", "license", "description", "generationTool"):
        assert root.get(key), key
    cs = root.find("CoSimulation")
    assert cs.get("modelIdentifier") == name
    assert cs.get("canHandleVariableCommunicationStepSize") == "true"
    assert cs.get("canGetAndSetFMUstate") == "true"
    assert root.find("DefaultExperiment").get("stepSize") == "0.02"
    defined = {u.get("name") for u in root.iter("Unit")}
    table = INTERFACES[name]
    for index, (sv, var) in enumerate(zip(root.find("ModelVariables"), table), start=1):
        assert (sv.get("name"), sv.get("valueReference")) == (var.name, str(index - 1))
        assert sv[0].get("unit") == var.unit
        assert var.unit is None or var.unit in defined
    outputs = [i for i, v in enumerate(table, start=1) if v.causality == OUTPUT]
    for tag in ("Outputs", "InitialUnknowns"):
        got = [int(u.get("index")) for u in root.find(f"ModelStructure/{tag}")]
        assert got == outputs, tag


def test_build_record_matches_the_sources(fmus_dir, tmp_path):
    fmu = fmus_dir / "DCMotor.fmu"
    assert build_info(fmu)["source_hash"] == source_hash()
    assert not is_stale(fmu)
    assert is_stale(tmp_path / "missing.fmu")
    (tmp_path / "junk.fmu").write_bytes(b"not a zip")
    assert is_stale(tmp_path / "junk.fmu")


def test_emc_fmu_equals_the_plain_controller_on_irregular_steps(kind_fmus_dir):
    params = EMCParams(discretization="exact", tau_m_s=0.05)
    plain = EMCController(params)
    with running(kind_fmus_dir, "EMCController", exact_discretization=True, tau_m=0.05) as s:
        t = 0.0
        rng = random.Random(3)
        for k, h in enumerate(irregular_steps(300, seed=1)):
            y, r, valid = rng.uniform(-8, 8), (6.0 if k < 150 else -4.0), rng.random() > 0.1
            s.set({"y": y, "r": r, "y_valid": valid})
            s.do_step(t, h)
            plain.update(t, y, r, valid)
            got = s.get(["u", "u_trk", "u_d", "y_m", "e_m", "y_bar", "x_d1", "x_d2", "n_lost"])
            want = {"u": plain.u, "u_trk": plain.u_trk, "u_d": plain.u_d, "y_m": plain.y_m,
                    "e_m": plain.e_m, "y_bar": plain.y_bar, "x_d1": plain.x_d1, "x_d2": plain.x_d2,
                    "n_lost": plain.n_lost}
            assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
            t += h


def test_pi_fmu_equals_the_plain_controller_on_irregular_steps(kind_fmus_dir):
    plain = PIController()
    with running(kind_fmus_dir, "PIController") as s:
        t = 0.0
        for k, h in enumerate(irregular_steps(200, seed=2)):
            y = 3.0 * math.sin(0.3 * k)
            s.set({"y": y, "r": 6.0})
            s.do_step(t, h)
            plain.update(t, y, 6.0)
            assert s.get(["u", "u_trk"]) == pytest.approx({"u": plain.u, "u_trk": plain.u_trk},
                                                          rel=1e-12, abs=1e-12)
            t += h


def test_motor_fmu_equals_the_plain_motor_on_irregular_steps(kind_fmus_dir):
    p = MotorParams(coulomb_nm=0.1, noise_std_rad_s=0.05, seed=9)
    plain = DCMotor(p)
    with running(kind_fmus_dir, "DCMotor", coulomb_friction=0.1, noise_std=0.05, seed=9) as s:
        t = 0.0
        for k, h in enumerate(irregular_steps(300, seed=3, lo=0.001, hi=0.5)):
            v, load = 10.0 * math.sin(0.1 * k), (0.2 if k > 100 else 0.0)
            s.set({"V": v, "load_torque": load})
            s.do_step(t, h)
            plain.step(h, v, load)
            got = s.get(["omega", "omega_meas", "theta", "current", "counts"])
            want = {"omega": plain.omega, "omega_meas": plain.omega_meas, "theta": plain.theta,
                    "current": plain.current, "counts": plain.counts}
            assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
            t += h


def test_robot_fmu_equals_the_plain_robot_on_irregular_steps(kind_fmus_dir):
    plain = DiffDriveRobot()
    names = ["x", "y", "theta", "v", "yaw_rate", "omega_left", "omega_right_meas"]
    with running(kind_fmus_dir, "DiffDriveRobot") as s:
        t = 0.0
        for k, h in enumerate(irregular_steps(150, seed=4)):
            vl, vr = 6.0 + 3 * math.sin(0.05 * k), 6.0 - 3 * math.sin(0.05 * k)
            s.set({"V_left": vl, "V_right": vr})
            s.do_step(t, h)
            plain.step(h, vl, vr)
            assert s.get(names) == pytest.approx({n: getattr(plain, n) for n in names},
                                                 rel=1e-12, abs=1e-12)
            t += h


def test_two_emc_instances_in_one_process_stay_independent(kind_fmus_dir):
    fmu = FMUFile(kind_fmus_dir / "EMCController.fmu")
    left, right = Slave(fmu, "left"), Slave(fmu, "right")
    try:
        for s, tau in ((left, 0.036), (right, 0.08)):
            s.setup(0.0)
            s.enter_initialization()
            s.set({"tau_m": tau})
            s.exit_initialization()
        pl, pr = EMCController(EMCParams(tau_m_s=0.036)), EMCController(EMCParams(tau_m_s=0.08))
        t = 0.0
        for h in irregular_steps(100, seed=5):
            left.set({"y": 1.0, "r": 6.0})
            right.set({"y": -2.0, "r": -4.0})
            left.do_step(t, h)
            right.do_step(t, h)
            assert left.get(["u"])["u"] == pytest.approx(pl.update(t, 1.0, 6.0), rel=1e-12)
            assert right.get(["u"])["u"] == pytest.approx(pr.update(t, -2.0, -4.0), rel=1e-12)
            t += h
    finally:
        left.free()
        right.free()
        fmu.close()


def test_free_and_reload(kind_fmus_dir):
    results = []
    for _ in range(3):
        with running(kind_fmus_dir, "DCMotor") as s:
            s.set({"V": 8.0})
            s.do_step(0.0, 0.1)
            results.append(s.get(["omega"])["omega"])
    assert results[0] > 0 and results == [results[0]] * 3


def _run(s, t0, steps, volts=8.0):
    t, out = t0, []
    for h in steps:
        s.set({"V": volts})
        s.do_step(t, h)
        out.append(s.get(["omega", "omega_meas", "theta"]))
        t += h
    return t, out


def test_get_set_state_then_continue_equals_the_uninterrupted_run(kind_fmus_dir):
    steps = irregular_steps(40, seed=6)
    with running(kind_fmus_dir, "DCMotor", noise_std=0.2, coulomb_friction=0.05) as s:
        t, _ = _run(s, 0.0, steps[:10])
        state = s.get_state()
        t_end, first = _run(s, t, steps[10:])
        s.set_state(state, t)
        _, again = _run(s, t, steps[10:])
        assert again == first
        data = s.serialize_state(state)
        s.free_state(state)
        restored = s.deserialize_state(data)
        s.set_state(restored, t)
        _, third = _run(s, t, steps[10:])
        assert third == first
        assert t_end > t


def test_reset_returns_to_the_initial_state(kind_fmus_dir):
    with running(kind_fmus_dir, "EMCController") as s:
        def sequence():
            t, out = 0.0, []
            for h in (0.02, 0.015, 0.03):
                s.set({"y": 1.0, "r": 6.0})
                s.do_step(t, h)
                out.append(s.get(["u", "y_m", "y_bar"]))
                t += h
            return out
        first = sequence()
        s.reset()
        s.setup(0.0)
        s.enter_initialization()
        s.exit_initialization()
        assert sequence() == first


def test_bad_input_is_an_fmi_failure_with_a_log_line_and_the_process_survives(kind_fmus_dir):
    with running(kind_fmus_dir, "EMCController") as s:
        s.set({"y": math.nan})
        with pytest.raises(FMUError) as err:
            s.do_step(0.0, 0.02)
        assert err.value.status == 3                    # fmi2Error (native, or the status shim)
        assert err.value.call == "fmi2DoStep" and err.value.time == 0.0
        assert any("y = nan: expected a finite number" in m for m in err.value.messages)
        s.set({"y": 0.5})
        s.do_step(0.0, 0.02)                            # corrected: the run goes on
        assert math.isfinite(s.get(["u"])["u"])


def test_wrong_communication_point_is_named(kind_fmus_dir):
    with running(kind_fmus_dir, "DCMotor") as s:
        s.do_step(0.0, 0.01)
        with pytest.raises(FMUError, match=r"expected currentCommunicationPoint = 0.01 .* but was 0.03"):
            s.do_step(0.03, 0.01)


def test_parameter_out_of_range_fails_initialization(kind_fmus_dir):
    fmu = FMUFile(kind_fmus_dir / "DCMotor.fmu")
    s = Slave(fmu, "bad")
    try:
        s.setup(0.0)
        s.enter_initialization()
        s.set({"tau_m": -1.0})
        with pytest.raises(FMUError, match="tau_m = -1.0"):
            s.exit_initialization()
    finally:
        s.free()
        fmu.close()
