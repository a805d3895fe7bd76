"""fmi2Error for every bad call. The FMUs' own checks, the value-reference and pointer checks and
logging with logging off run on both kinds (pythonfmu behind the status shim in front of its
binary, emc_fmu/shim/fmi2_status_shim.c, and native C); the shim's own matters (sealing after
fmi2Fatal, any pythonfmu FMU, the build without it) on the pythonfmu kind."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import textwrap
import zipfile

import pytest
from fmpy.fmi1 import FMICallException

from cosim.fmu import FMUError, FMUFile, Slave
from emc_fmu import statusshim
from emc_fmu.build import FMU_NAMES, BuildError, BuildWarning, build, build_info
from emc_fmu.fmi.interface import INTERFACES
from emc_fmu.statusshim import add_status_shim, inner_library, variable_types

OK, WARNING, DISCARD, ERROR, FATAL = range(5)


@pytest.fixture
def open_slave(kind_fmus_dir):
    """open_slave(name, instance=None, logging_on=True, init=True, **params) -> Slave of the
    kind under test (pythonfmu with the status shim, or native), initialized with ``params``
    unless ``init`` is false; all freed at the end."""
    opened = []

    def make(name, instance=None, logging_on=True, init=True, fmu_dir=None, **params):
        fmu = FMUFile((fmu_dir or kind_fmus_dir) / f"{name}.fmu")
        s = Slave(fmu, instance or name, logging_on=logging_on)
        opened.append((s, fmu))
        if init:
            s.setup(0.0)
            s.enter_initialization()
            if params:
                s.set(params)
            s.exit_initialization()
        return s

    yield make
    for s, fmu in reversed(opened):
        s.free()
        fmu.close()


def refused(call, *args):
    """The FMUError of a call that must fail."""
    with pytest.raises(FMUError) as err:
        call(*args)
    return err.value


# ------------------------------------------------------------------ the FMUs' own checks
@pytest.mark.parametrize("name, inputs", [
    ("EMCController", {"y": 1.0, "r": 6.0}),
    ("PIController", {"y": 1.0, "r": 6.0}),
    ("DCMotor", {"V": 3.0}),
    ("DiffDriveRobot", {"V_left": 3.0, "V_right": 2.0}),
])
@pytest.mark.parametrize("t, h, words", [
    (0.03, 0.01, "expected currentCommunicationPoint = 0.02 (the end of the previous step) but was 0.03"),
    (0.02, 0.0, "communicationStepSize = 0.0: expected a finite step > 0 s"),
    (0.02, -0.01, "communicationStepSize = -0.01: expected a finite step > 0 s"),
    (0.02, math.nan, "communicationStepSize = nan: expected a finite step > 0 s"),
    (0.02, math.inf, "communicationStepSize = inf: expected a finite step > 0 s"),
    (math.nan, 0.01, "but was nan"),
])
def test_a_bad_doStep_is_fmi2Error_naming_the_values_and_changes_nothing(open_slave, name, inputs,
                                                                         t, h, words):
    s = open_slave(name)
    s.set(inputs)
    s.do_step(0.0, 0.02)
    outputs = [v.name for v in INTERFACES[name] if v.causality == "output"]
    before = s.get(outputs)
    err = refused(s.do_step, t, h)
    assert err.status == ERROR and err.call == "fmi2DoStep"
    assert any(words in m for m in err.messages), err.messages
    assert s.get(outputs) == before                      # a refused call changes nothing
    s.do_step(0.02, 0.01)                                # the master corrects it and goes on
    assert s.get(outputs) != before


@pytest.mark.parametrize("name, variable, value", [
    ("EMCController", "y", math.nan), ("EMCController", "r", math.inf),
    ("PIController", "y", -math.inf), ("DCMotor", "V", math.nan),
    ("DCMotor", "load_torque", math.inf), ("DiffDriveRobot", "V_right", math.nan),
])
def test_a_non_finite_input_is_fmi2Error_at_the_step(open_slave, name, variable, value):
    s = open_slave(name)
    s.set({variable: value})
    err = refused(s.do_step, 0.0, 0.02)
    assert err.status == ERROR
    assert any(f"{variable} = {value!r}: expected a finite number" in m for m in err.messages)


@pytest.mark.parametrize("name, params, words", [
    ("EMCController", {"tau_m": -0.1}, "tau_m = -0.1"),
    ("EMCController", {"mu_R": 1.5}, "mu_R = 1.5"),
    ("PIController", {"Kp": math.nan}, "Kp = nan"),
    ("DCMotor", {"tau_a": 0.0}, "tau_a = 0.0"),
    ("DCMotor", {"counts_per_rev": -5}, "counts_per_rev = -5"),
    ("DiffDriveRobot", {"wheel_radius": -0.03}, "wheel_radius = -0.03"),
])
def test_a_parameter_out_of_range_is_fmi2Error_at_exitInitializationMode(open_slave, name, params,
                                                                          words):
    s = open_slave(name, init=False)
    s.setup(0.0)
    s.enter_initialization()
    s.set(params)
    with pytest.raises(FMICallException) as err:        # the FMU's own status, not the log
        s._slave.exitInitializationMode()
    assert err.value.status == ERROR
    assert any(words in r.message and r.status == ERROR for r in s.log), [r.message for r in s.log]
    assert refused(s.do_step, 0.0, 0.02).status == ERROR


def test_setting_an_output_or_a_fixed_parameter_late_is_fmi2Error_at_the_setter(open_slave):
    s = open_slave("DCMotor")
    err = refused(s.set, {"omega": 3.0})
    assert (err.status, err.call) == (ERROR, "fmi2SetReal")
    assert any("omega is an output and cannot be set" in m for m in err.messages)
    s2 = open_slave("DCMotor", instance="late")
    err = refused(s2.set, {"tau_m": 0.05})
    assert err.status == ERROR and any("set after initialization" in m for m in err.messages)


def test_a_non_finite_start_time_is_fmi2Error(open_slave):
    s = open_slave("PIController", init=False)
    err = refused(s.setup, math.nan)
    assert err.status == ERROR and any("startTime = nan" in m for m in err.messages)


# ------------------------------------------------------------------ the shim's own checks
@pytest.mark.parametrize("name", FMU_NAMES)
def test_the_shims_table_is_the_interface_table(fmus_dir, name):
    with zipfile.ZipFile(fmus_dir / f"{name}.fmu") as z:
        ident, types = variable_types(z.read("modelDescription.xml"))
        names = z.namelist()
    letter = {"Real": "R", "Integer": "I", "Boolean": "B"}
    assert ident == name
    assert types == "".join(letter[v.type] for v in INTERFACES[name])
    assert f"binaries/linux64/{inner_library(name)}" in names and f"binaries/linux64/{name}.so" in names
    assert build_info(fmus_dir / f"{name}.fmu")["status_shim"] == ["linux64"]


def test_unknown_or_mistyped_value_references_are_fmi2Error_not_a_crash(open_slave):
    s = open_slave("EMCController")
    f = s._slave
    n = len(INTERFACES["EMCController"])
    real_vr = next(i for i, v in enumerate(INTERFACES["EMCController"]) if v.type == "Real")
    bool_vr = next(i for i, v in enumerate(INTERFACES["EMCController"]) if v.type == "Boolean")
    for call, args, words in [
        (f.getReal, ([n],), f"vr[0] = {n} is not a known variable of EMCController"),
        (f.setReal, ([real_vr, 10_000], [1.0, 2.0]), "vr[1] = 10000 is not a known variable"),
        (f.getInteger, ([real_vr],), f"vr[0] = {real_vr} is a Real variable of EMCController:"
                                     " expected the value reference of an Integer variable"),
        (f.getBoolean, ([real_vr],), "expected the value reference of a Boolean variable"),
        (f.getReal, ([bool_vr],), f"vr[0] = {bool_vr} is a Boolean variable"),
        (f.getString, ([0],), "expected the value reference of a String variable"),
    ]:
        mark = s.n_logged
        with pytest.raises(FMICallException) as err:
            call(*args)
        assert err.value.status == ERROR
        assert any(words in r.message for r in s.since(mark)), [r.message for r in s.since(mark)]
    assert f.getReal([real_vr]) is not None              # the instance still works
    s.do_step(0.0, 0.02)


def test_null_arrays_are_fmi2Error_not_a_crash(open_slave):
    s = open_slave("DCMotor")
    dll, comp = s._slave.dll, s._slave.component
    mark = s.n_logged
    assert dll.fmi2GetReal(comp, None, 2, None) == ERROR
    assert dll.fmi2SetBoolean(comp, None, 1, None) == ERROR
    assert dll.fmi2GetRealStatus(comp, 2, None) == ERROR
    assert dll.fmi2GetReal(comp, None, 0, None) == OK       # nvr = 0: nothing to read
    assert sum("expected two arrays of nvr elements" in r.message for r in s.since(mark)) == 2
    s.do_step(0.0, 0.01)


def test_a_percent_sign_reaches_the_host_as_written(open_slave):
    s = open_slave("DCMotor", instance="motor 100%s %d")
    err = refused(s.do_step, 0.5, 0.01)
    assert any(m.startswith("motor 100%s %d: doStep(") for m in err.messages), err.messages
    mark = s.n_logged
    with pytest.raises(FMICallException):
        s._slave.getReal([999])
    assert s.since(mark)[0].message.startswith("motor 100%s %d: fmi2GetReal: vr[0] = 999")


def test_errors_are_logged_even_with_logging_off(open_slave):
    s = open_slave("EMCController", logging_on=False)
    s.set({"y": math.nan})
    err = refused(s.do_step, 0.0, 0.02)
    assert err.status == ERROR and any("y = nan" in m for m in err.messages)


# ------------------------------------------------------------------ any pythonfmu FMU
@pytest.fixture(scope="session")
def shimmed_faulty(faulty_fmu, tmp_path_factory):
    """tests/fmus/FaultyPlant.py (a plain pythonfmu FMU) with the status shim put in front."""
    path = tmp_path_factory.mktemp("shimmed") / "FaultyPlant.fmu"
    shutil.copy(faulty_fmu, path)
    return add_status_shim(path)


def faulty(fmu_path, mode, fail_at, logging_on=True):
    fmu = FMUFile(fmu_path)
    s = Slave(fmu, "faulty", logging_on=logging_on)
    s.setup(0.0)
    s.enter_initialization()
    s.set({"mode": mode, "fail_at": fail_at})
    s.exit_initialization()
    return s, fmu


def test_the_shim_turns_pythonfmus_discard_with_an_error_log_into_fmi2Error(faulty_fmu,
                                                                            shimmed_faulty):
    for path, status in ((faulty_fmu, DISCARD), (shimmed_faulty, ERROR)):
        s, fmu = faulty(path, 1, 0.05)
        try:
            s.do_step(0.0, 0.02)
            err = refused(s.do_step, 0.02, 0.04)
            assert err.status == status and any("injected failure" in m for m in err.messages)
        finally:
            s.free()
            fmu.close()


@pytest.mark.parametrize("logging_on, categories, expect", [
    (True, None, {"info", "warning", "injected"}),
    (False, None, {"injected"}),                       # errors always reach the host
    (True, ["logStatusWarning"], {"warning", "injected"}),
    (True, ["logAll"], {"info", "injected"}),
    (False, ["logAll"], {"injected"}),
])
def test_messages_below_error_follow_the_hosts_logging_wishes(shimmed_faulty, logging_on,
                                                              categories, expect):
    s, fmu = faulty(shimmed_faulty, 5, 0.05)
    try:
        if categories is not None or not logging_on:
            s._slave.setDebugLogging(logging_on, categories or [])
        mark = s.n_logged
        s.do_step(0.0, 0.02)
        refused(s.do_step, 0.02, 0.04)
        seen = {m.split(":")[0].split()[0] for m in (r.message for r in s.since(mark))}
        assert seen == expect
    finally:
        s.free()
        fmu.close()


FATAL_SCRIPT = textwrap.dedent('''
    import json, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(sys.argv[1])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
    s.instantiate(loggingOn=True)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([vr["fail_at"]], [0.05])
    s.setInteger([vr["mode"]], [2])
    s.exitInitializationMode()
    statuses = []
    for call in (lambda: s.doStep(0.0, 0.02), lambda: s.doStep(0.02, 0.04),
                 lambda: s.getReal([vr["omega_meas"]]), lambda: s.doStep(0.06, 0.02),
                 lambda: s.reset()):
        try:
            call()
            statuses.append(0)
        except FMICallException as e:
            statuses.append(e.status)
    s.freeInstance()
    print(json.dumps(statuses))
''')


def test_after_fmi2Fatal_the_instance_is_sealed_and_the_host_survives(shimmed_faulty, tmp_path):
    """A Python exception is fmi2Fatal; pythonfmu would let later calls through to Python
    objects it has released. Through the shim they all return fmi2Fatal and freeing is safe."""
    script = tmp_path / "fatal.py"
    script.write_text(FATAL_SCRIPT)
    run = subprocess.run([sys.executable, str(script), str(shimmed_faulty)], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout.strip().splitlines()[-1]) == [OK, FATAL, FATAL, FATAL, FATAL]
    assert "fmi2GetReal refused: the instance returned fmi2Fatal earlier" in run.stdout + run.stderr


def test_add_status_shim_refuses_what_it_cannot_wrap(shimmed_faulty, tmp_path):
    with pytest.raises(BuildError, match="already has the status shim"):
        add_status_shim(shimmed_faulty)
    bad = tmp_path / "x.fmu"
    bad.write_bytes(b"not a zip")
    with pytest.raises(BuildError, match="not a readable FMU"):
        add_status_shim(bad)
    with pytest.raises(BuildError, match="used by variables of two types"):
        variable_types(b'<fmiModelDescription><CoSimulation modelIdentifier="M"/><ModelVariables>'
                       b'<ScalarVariable name="a" valueReference="0"><Real/></ScalarVariable>'
                       b'<ScalarVariable name="b" valueReference="0"><Integer/></ScalarVariable>'
                       b'</ModelVariables></fmiModelDescription>')
    assert variable_types(b'<fmiModelDescription><CoSimulation modelIdentifier="M"/><ModelVariables>'
                          b'<ScalarVariable name="a" valueReference="2"><Boolean/></ScalarVariable>'
                          b'</ModelVariables></fmiModelDescription>') == ("M", "--B")


# ------------------------------------------------------------------ building without the shim
def test_without_the_shim_refusals_are_discard_with_an_error_log(tmp_path):
    out = tmp_path / "noshim"
    build(out, names=("DCMotor",), shim="off")
    fmu = out / "DCMotor.fmu"
    with zipfile.ZipFile(fmu) as z:
        assert f"binaries/linux64/{inner_library('DCMotor')}" not in z.namelist()
    assert build_info(fmu)["status_shim"] == []
    f = FMUFile(fmu)
    s = Slave(f, "m")
    try:
        s.setup(0.0)
        s.enter_initialization()
        s.exit_initialization()
        err = refused(s.do_step, 0.5, 0.01)
        assert err.status == DISCARD and any("but was 0.5" in m for m in err.messages)
    finally:
        s.free()
        f.close()


def test_shim_on_without_a_compiler_is_a_clear_build_error(tmp_path, monkeypatch):
    monkeypatch.setattr(statusshim, "find_compiler", lambda: None)
    with pytest.raises(BuildError, match="no C compiler found.*--shim off"):
        build(tmp_path / "x", names=("PIController",), shim="on")
    assert not (tmp_path / "x").exists()
    with pytest.warns(BuildWarning, match="without the status shim: no C compiler"):
        paths = build(tmp_path / "y", names=("PIController",), shim="auto")
    assert build_info(paths[0])["status_shim"] == []
    with pytest.raises(BuildError, match="shim = 'yes'"):
        build(tmp_path / "z", names=("PIController",), shim="yes")


def test_a_broken_compiler_is_named(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(BuildError, match="cannot run the C compiler .*no-such-cc"):
        build(tmp_path / "x", names=("PIController",), shim="on")
    monkeypatch.setenv("CC", "false")                  # runs, fails
    with pytest.raises(BuildError, match="compiling the status shim failed"):
        build(tmp_path / "x", names=("PIController",), shim="on")
    assert not (tmp_path / "x").exists()               # nothing half-built is left


LOAD_CYCLES_SCRIPT = textwrap.dedent('''
    import json, sys
    from cosim.fmu import FMUFile, Slave

    def loaded():
        with open("/proc/self/maps") as f:
            return sorted({line.split(None, 5)[5].strip() for line in f
                           if len(line.split(None, 5)) == 6 and "_pythonfmu.so" in line})

    peak = 0
    for i in range(12):            # every FMUFile is a new extraction folder, a new path
        fmu = FMUFile(sys.argv[1])
        s = Slave(fmu, f"m{i}")
        s.setup(0.0)
        s.enter_initialization()
        s.exit_initialization()
        s.do_step(0.0, 0.01)
        peak = max(peak, len(loaded()))
        s.free()
        fmu.close()
    print(json.dumps({"peak": peak, "after": len(loaded())}))
''')


def test_pythonfmus_binary_is_unloaded_with_the_last_instance(fmus_dir, tmp_path):
    """Each extraction of an FMU is a new path: without unloading, every load would leave a
    copy of pythonfmu's binary (and its Python state) in the host. As with pythonfmu alone,
    at most the first copy stays (pythonfmu's first load cannot be unloaded)."""
    script = tmp_path / "cycles.py"
    script.write_text(LOAD_CYCLES_SCRIPT)
    run = subprocess.run([sys.executable, str(script), str(fmus_dir / "DCMotor.fmu")],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    counts = json.loads(run.stdout.strip().splitlines()[-1])
    assert counts["peak"] <= 2 and counts["after"] <= 1, counts


EXIT_SCRIPT = textwrap.dedent('''
    import sys
    from pathlib import Path
    from cosim.fmu import FMUFile, Slave
    d = Path(sys.argv[1])
    for i in range(150):
        files = [FMUFile(d / "EMCController.fmu"), FMUFile(d / "DCMotor.fmu")]
        slaves = [Slave(f, f"x{i}") for f in files]
        for s in slaves:
            s.setup(0.0)
            s.enter_initialization()
            s.exit_initialization()
            s.do_step(0.0, 0.01)
        for s in slaves:
            s.free()
        for f in files:
            f.close()
    print("done")
''')


def test_a_host_that_loaded_the_fmus_many_times_exits_cleanly(fmus_dir, tmp_path):
    """Regression: with every extraction's copy of pythonfmu's binary kept loaded, a process
    that had loaded the FMUs 150 times aborted at exit ("corrupted double-linked list", 6 runs
    of 6 with the first version of the shim)."""
    script = tmp_path / "exit.py"
    script.write_text(EXIT_SCRIPT)
    run = subprocess.run([sys.executable, str(script), str(fmus_dir)], capture_output=True,
                         text=True, timeout=300)
    assert (run.returncode, run.stdout.strip()) == (0, "done"), run.stderr[-2000:]
