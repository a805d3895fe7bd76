"""The native FMUs (C, no Python on the host): the same interface as the pythonfmu kind, the same
trajectories as the plain Python models on irregular steps, binaries that need only the C
library and libm, and a source FMU that fmpy can compile itself."""

from __future__ import annotations

import math
import zipfile
from xml.etree import ElementTree as ET

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim.fmu import FMUError, FMUFile, Slave
from emc_fmu import (DCMotor, DiffDriveRobot, EMCController, EMCParams, MotorParams, PIController,
                     PIParams, RobotParams)
from emc_fmu.build import FMU_NAMES, build_info, is_stale
from emc_fmu.errors import ModelError
from emc_fmu.fmi.interface import INTERFACES
from emc_fmu.native import binfmt
from emc_fmu.native.build import FMI2_CS_FUNCTIONS, c_sources, model_guid, source_hash

PROPERTY = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


def xml_of(fmu) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


# ------------------------------------------------------------------ the FMU files
@pytest.mark.parametrize("name", FMU_NAMES)
def test_the_interface_is_the_pythonfmu_kinds(fmus_dir, native_fmus_dir, name):
    py, nat = xml_of(fmus_dir / f"{name}.fmu"), xml_of(native_fmus_dir / f"{name}.fmu")
    for tag in ("ModelVariables", "UnitDefinitions", "ModelStructure", "LogCategories",
                "DefaultExperiment"):
        assert ET.tostring(nat.find(tag)) == ET.tostring(py.find(tag)), tag
    for key in ("modelName", "description", "author", "version", "license", "copyright",
                "variableNamingConvention"):
        assert nat.get(key) == py.get(key), key
    assert nat.get("guid") != py.get("guid")
    assert "native C" in nat.get("generationTool") and "PythonFMU" in py.get("generationTool")
    cs = nat.find("CoSimulation")
    assert cs.get("needsExecutionTool") == "false"
    for flag in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                 "canSerializeFMUstate"):
        assert cs.get(flag) == py.find("CoSimulation").get(flag) == "true"


@pytest.mark.parametrize("name", FMU_NAMES)
def test_the_sources_are_listed_and_shipped(native_fmus_dir, name):
    files = [f.get("name") for f in xml_of(native_fmus_dir / f"{name}.fmu").iter("File")]
    assert files == [p.split("/")[-1] for p in c_sources(name)]
    with zipfile.ZipFile(native_fmus_dir / f"{name}.fmu") as z:
        shipped = {n[len("sources/"):] for n in z.namelist() if n.startswith("sources/")}
        config = z.read("sources/model_config.h").decode()
    assert set(files) <= shipped and {"model_config.h", "fmi2Functions.h"} <= shipped
    for vr, v in enumerate(INTERFACES[name]):   # generated from the table, not written by hand
        assert f"VR_{v.name.replace('.', '_')} = {vr}" in config


def test_the_guid_follows_the_sources(native_fmus_dir):
    digest = source_hash()
    assert xml_of(native_fmus_dir / "DCMotor.fmu").get("guid") == model_guid("DCMotor", digest)
    assert model_guid("DCMotor", digest) != model_guid("DCMotor", "0" * 12)
    assert len({model_guid(n, digest) for n in FMU_NAMES}) == len(FMU_NAMES)


def test_build_record_and_staleness(native_fmus_dir, fmus_dir):
    fmu = native_fmus_dir / "PIController.fmu"
    info = build_info(fmu)
    assert info["kind"] == "native" and info["source_hash"] == source_hash()
    assert "linux64" in info["platforms"]
    assert not is_stale(fmu, "native")
    assert is_stale(fmu, "python")                       # the other kind is not this one
    assert is_stale(fmus_dir / "PIController.fmu", "native")


# ------------------------------------------------------------------ the binaries
def _binary(fmu, platform, ext, tmp_path):
    with zipfile.ZipFile(fmu) as z:
        name = f"binaries/{platform}/{fmu.stem}{ext}"
        if name not in z.namelist():
            return None
        z.extract(name, tmp_path)
    return tmp_path / name


@pytest.mark.parametrize("name", FMU_NAMES)
def test_the_linux64_binary_needs_only_libc_and_libm(native_fmus_dir, name, tmp_path):
    info = binfmt.inspect(_binary(native_fmus_dir / f"{name}.fmu", "linux64", ".so", tmp_path))
    assert (info.format, info.machine, info.bits, info.is_shared_library) == ("ELF", "x86_64", 64, True)
    assert set(info.needed) <= {"libc.so.6", "libm.so.6"}, info.needed
    assert not [s for s in info.undefined if s.startswith(("Py", "_Py", "dl"))], info.undefined
    assert set(info.exports) == FMI2_CS_FUNCTIONS      # the FMI functions, nothing of ours


@pytest.mark.parametrize("platform, ext, fmt", [("win64", ".dll", "PE"),
                                                ("darwin64", ".dylib", "Mach-O")])
@pytest.mark.parametrize("name", FMU_NAMES)
def test_the_cross_compiled_binaries_export_every_fmi2_function(native_fmus_dir, name, platform,
                                                                ext, fmt, tmp_path):
    path = _binary(native_fmus_dir / f"{name}.fmu", platform, ext, tmp_path)
    if path is None:
        pytest.skip(f"no {platform} binary: Zig is not installed (pip install ziglang)")
    info = binfmt.inspect(path)
    assert (info.format, info.machine, info.bits, info.is_shared_library) == (fmt, "x86_64", 64, True)
    assert FMI2_CS_FUNCTIONS <= set(info.exports)
    assert not [s for s in info.undefined if "Py" in s]


# ------------------------------------------------------------------ trajectories
def far_apart(got: dict, want: dict) -> list[str]:
    """The native FMU against the plain model: the values more than 1e-12 relative apart (in
    practice they are bit for bit); NaN is never close."""
    return [f"{k}: FMU {float(got[k]).hex()} != plain {float(w).hex()}" for k, w in want.items()
            if not (got[k] == w or abs(got[k] - w) <= max(1e-12 * abs(w), 1e-300))]


def run_pair(fmu_path, params: dict, plain_step, outputs, inputs_and_steps) -> list[str]:
    """Drive the FMU and its plain twin over (inputs, h) pairs: what differed at the first step
    that differs ([] when none does). A step the plain model refuses must be refused by the FMU
    with the same words, and ends the run."""
    fmu = FMUFile(fmu_path)
    s = Slave(fmu, "twin")
    try:
        s.setup(0.0)
        s.enter_initialization()
        s.set(params)
        s.exit_initialization()
        t = 0.0
        for inputs, h in inputs_and_steps:
            s.set(inputs)
            try:
                want = plain_step(t, h, inputs)
            except ModelError as exc:
                try:
                    s.do_step(t, h)
                except FMUError as err:
                    if any(str(exc) in m for m in err.messages):
                        return []
                    return [f"step at t = {t!r}: plain refused with {str(exc)!r}, "
                            f"FMU with {err.messages}"]
                return [f"step at t = {t!r}: plain refused with {str(exc)!r}, the FMU accepted it"]
            s.do_step(t, h)
            bad = far_apart(s.get(outputs), want)
            if bad:
                return [f"step at t = {t!r}, h = {h!r}, inputs {inputs}: " + "; ".join(bad)]
            t += h
        return []
    finally:
        s.free()
        fmu.close()


steps = st.one_of(st.sampled_from([1e-6, 10.0, 0.01, 0.03]), st.floats(1e-6, 0.5))


@PROPERTY
@given(data=st.data(), exact=st.booleans(), rejection=st.booleans(),
       tau=st.floats(0.01, 0.2), n=st.integers(1, 60))
def test_native_emc_equals_the_plain_controller(native_fmus_dir, data, exact, rejection, tau, n):
    plain = EMCController(EMCParams(tau_m_s=tau, discretization="exact" if exact else "euler",
                                    disturbance_rejection=rejection))
    seq = [({"y": data.draw(st.floats(-20, 20)), "r": data.draw(st.floats(-15, 15)),
             "y_valid": data.draw(st.booleans())}, data.draw(steps)) for _ in range(n)]
    outputs = ["u", "u_bar", "u_trk", "u_d", "y_m", "e_m", "y_bar", "x_d1", "x_d2", "interval",
               "saturated", "n_lost"]

    def step(t, h, i):
        plain.update(t, i["y"], i["r"], i["y_valid"])
        return {"u": plain.u, "u_bar": plain.u_bar, "u_trk": plain.u_trk, "u_d": plain.u_d,
                "y_m": plain.y_m, "e_m": plain.e_m, "y_bar": plain.y_bar, "x_d1": plain.x_d1,
                "x_d2": plain.x_d2, "interval": plain.interval_s, "saturated": plain.saturated,
                "n_lost": plain.n_lost}
    params = {"tau_m": tau, "exact_discretization": exact, "disturbance_rejection": rejection}
    assert not run_pair(native_fmus_dir / "EMCController.fmu", params, step, outputs, seq)


@PROPERTY
@given(data=st.data(), kp=st.floats(0, 5), ki=st.floats(0, 50), n=st.integers(1, 60))
def test_native_pi_equals_the_plain_controller(native_fmus_dir, data, kp, ki, n):
    plain = PIController(PIParams(kp=kp, ki=ki))
    seq = [({"y": data.draw(st.floats(-20, 20)), "r": data.draw(st.floats(-15, 15)),
             "y_valid": data.draw(st.booleans())}, data.draw(steps)) for _ in range(n)]

    def step(t, h, i):
        plain.update(t, i["y"], i["r"], i["y_valid"])
        return {"u": plain.u, "u_trk": plain.u_trk, "u_p": plain.u_p, "u_i": plain.u_i,
                "e": plain.e, "n_lost": plain.n_lost}
    assert not run_pair(native_fmus_dir / "PIController.fmu", {"Kp": kp, "Ki": ki}, step,
                        ["u", "u_trk", "u_p", "u_i", "e", "n_lost"], seq)


motor_params = st.fixed_dictionaries({
    "coulomb_friction": st.sampled_from([0.0, 0.02, 0.3]),
    "noise_std": st.sampled_from([0.0, 0.1]),
    "seed": st.integers(-2**31, 2**31 - 1),
    "counts_per_rev": st.sampled_from([1, 720, 4096]),
    "tau_m": st.floats(0.01, 0.1)})


def _motor(p, prefix=""):
    return MotorParams(coulomb_nm=p[prefix + "coulomb_friction"], noise_std_rad_s=p[prefix + "noise_std"],
                       seed=p[prefix + "seed"], counts_per_rev=p[prefix + "counts_per_rev"],
                       tau_m_s=p[prefix + "tau_m"])


@PROPERTY
@given(data=st.data(), params=motor_params, n=st.integers(1, 40))
def test_native_motor_equals_the_plain_motor(native_fmus_dir, data, params, n):
    plain = DCMotor(_motor(params))
    seq = [({"V": data.draw(st.floats(-20, 20)), "load_torque": data.draw(st.floats(-0.5, 0.5)),
             "sample": data.draw(st.booleans())}, data.draw(steps)) for _ in range(n)]
    outputs = ["omega", "omega_meas", "theta", "current", "voltage", "counts"]

    def step(t, h, i):
        plain.step(h, i["V"], i["load_torque"], sample=i["sample"])
        return {"omega": plain.omega, "omega_meas": plain.omega_meas, "theta": plain.theta,
                "current": plain.current, "voltage": plain.voltage, "counts": plain.counts}
    assert not run_pair(native_fmus_dir / "DCMotor.fmu", params, step, outputs, seq)


@PROPERTY
@given(data=st.data(), left=motor_params, right=motor_params, substep=st.floats(1e-4, 0.05),
       n=st.integers(1, 25))
def test_native_robot_equals_the_plain_robot(native_fmus_dir, data, left, right, substep, n):
    params = {**{f"left.{k}": v for k, v in left.items()},
              **{f"right.{k}": v for k, v in right.items()}, "substep": substep}
    plain = DiffDriveRobot(RobotParams(left=_motor(left), right=_motor(right), substep_s=substep))
    small = st.one_of(st.sampled_from([1e-6, 0.01, 0.03]), st.floats(1e-6, 0.3))
    seq = [({"V_left": data.draw(st.floats(-15, 15)), "V_right": data.draw(st.floats(-15, 15)),
             "load_left": data.draw(st.floats(-0.2, 0.2)), "load_right": 0.0,
             "sample": data.draw(st.booleans())}, data.draw(small)) for _ in range(n)]
    outputs = ["x", "y", "theta", "v", "yaw_rate", "omega_left", "omega_right",
               "omega_left_meas", "omega_right_meas"]

    def step(t, h, i):
        plain.step(h, i["V_left"], i["V_right"], i["load_left"], i["load_right"], sample=i["sample"])
        return {k: getattr(plain, k) for k in outputs}
    assert not run_pair(native_fmus_dir / "DiffDriveRobot.fmu", params, step, outputs, seq)


def test_encoder_noise_draws_pythons_numbers(native_fmus_dir, fmus_dir):
    """The same seed gives the same noisy measurements in the plain model and both kinds."""
    runs = []
    for d in (native_fmus_dir, fmus_dir):
        with FMUFile(d / "DCMotor.fmu") as fmu:
            s = Slave(fmu, "noisy")
            s.setup(0.0)
            s.enter_initialization()
            s.set({"noise_std": 0.3, "seed": 12345})
            s.exit_initialization()
            out = []
            for k in range(200):
                s.set({"V": 6.0})
                s.do_step(k * 0.01, 0.01)
                out.append(s.get(["omega_meas"])["omega_meas"])
            s.free()
            runs.append(out)
    plain = DCMotor(MotorParams(noise_std_rad_s=0.3, seed=12345))
    want = []
    for _ in range(200):
        plain.step(0.01, 6.0)
        want.append(plain.omega_meas)
    assert runs[0] == want == runs[1]
    assert len(set(want)) > 150                           # the noise is there


# ------------------------------------------------------------------ error paths
@pytest.mark.parametrize("name, params, words", [
    ("DiffDriveRobot", {"left.tau_m": -0.1}, "left.tau_m = -0.1: expected a finite value > 0"),
    ("DiffDriveRobot", {"right.counts_per_rev": 0}, "right.counts_per_rev = 0: expected an integer >= 1"),
    ("DCMotor", {"omega0": math.inf}, "omega0 = inf: expected a finite number"),
    ("EMCController", {"mu_N2": 0.0}, "mu_N[1] = 0.0: expected a continuous-time eigenvalue < 0"),
    ("EMCController", {"ts_initial": 0.0}, "ts_initial = 0.0: expected a finite value > 0"),
])
def test_parameter_messages_are_the_same_in_both_kinds(kind_fmus_dir, name, params, words):
    with FMUFile(kind_fmus_dir / f"{name}.fmu") as fmu:
        s = Slave(fmu, "p")
        try:
            s.setup(0.0)
            s.enter_initialization()
            s.set(params)
            with pytest.raises(FMUError) as err:
                s.exit_initialization()
            assert err.value.status == 3
            assert any(f"p: exitInitializationMode: parameter out of range: {words}" in m
                       for m in err.value.messages), err.value.messages
        finally:
            s.free()


def test_a_diverging_euler_model_is_refused_with_the_hint(kind_fmus_dir):
    with FMUFile(kind_fmus_dir / "EMCController.fmu") as fmu:
        s = Slave(fmu, "e")
        try:
            s.setup(0.0)
            s.enter_initialization()
            s.exit_initialization()
            t, h = 0.0, 5.0          # with every measurement lost the model runs open loop
            with pytest.raises(FMUError) as err:
                for _ in range(400):
                    s.set({"y": 1.0, "r": 6.0, "y_valid": False})
                    s.do_step(t, h)
                    t += h
            assert any("internal model diverged" in m and "2 tau_m = 0.07211 s" in m
                       for m in err.value.messages), err.value.messages
        finally:
            s.free()
