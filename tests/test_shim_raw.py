"""The FMU binaries against a host that calls the FMI 2.0 C functions directly (ctypes), the way
a careless or unusual host would: arguments of fmi2Instantiate, FMU-state buffers, calls from
inside the logger (both kinds: the status shim in front of pythonfmu, and native C); text with
printf directives and errors logged in the slave's __init__ (the pythonfmu kind). Each case
that crashed or misbehaved before the shim guarded it runs in a subprocess."""

from __future__ import annotations

import ctypes as C
import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from emc_fmu.fmi.interface import INTERFACES
from emc_fmu.statusshim import add_status_shim

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
CO_SIMULATION, MODEL_EXCHANGE = 1, 0

LOGGER = C.CFUNCTYPE(None, C.c_void_p, C.c_char_p, C.c_int, C.c_char_p, C.c_char_p)


class Callbacks(C.Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", C.c_void_p), ("freeMemory", C.c_void_p),
                ("stepFinished", C.c_void_p), ("componentEnvironment", C.c_void_p)]


class RawHost:
    """The FMU's linux64 binary loaded with ctypes; ``messages`` collects (status, text)."""

    def __init__(self, unzipped: Path, model_identifier: str, guid: str):
        self.dir, self.guid = unzipped, guid.encode()
        self.lib = C.CDLL(str(unzipped / "binaries" / "linux64" / f"{model_identifier}.so"))
        self.lib.fmi2Instantiate.restype = C.c_void_p
        self.lib.fmi2Instantiate.argtypes = [C.c_char_p, C.c_int, C.c_char_p, C.c_char_p,
                                             C.c_void_p, C.c_int, C.c_int]
        self.lib.fmi2FreeInstance.argtypes = [C.c_void_p]
        self.messages: list[tuple[int, str]] = []
        self.unsafe = 0           # messages that a printf-style logger would misread
        self.hook = None

        @LOGGER
        def logger(env, name, status, category, message):
            # the message is a printf format; the shim never passes arguments, so a safe one
            # has only '%%' pairs, and printing it undoubles them
            raw = (message or b"").decode()
            self.unsafe += "%" in raw.replace("%%", "")
            self.messages.append((status, raw.replace("%%", "%")))
            if self.hook:
                self.hook()

        self._logger = logger
        self.callbacks = Callbacks(logger, None, None, None, None)

    def resources(self) -> bytes:
        return (self.dir / "resources").as_uri().encode()

    def instantiate(self, name=b"raw", fmu_type=CO_SIMULATION, guid=None, resources=None):
        c = self.lib.fmi2Instantiate(name, fmu_type, self.guid if guid is None else guid,
                                     self.resources() if resources is None else resources,
                                     C.byref(self.callbacks), 0, 1)
        return C.c_void_p(c) if c else None

    def initialize(self, c) -> list[int]:
        return [self.lib.fmi2SetupExperiment(c, 0, C.c_double(0), C.c_double(0), 0, C.c_double(0)),
                self.lib.fmi2EnterInitializationMode(c), self.lib.fmi2ExitInitializationMode(c)]

    def step(self, c, t, h) -> int:
        return self.lib.fmi2DoStep(c, C.c_double(t), C.c_double(h), 1)

    def free(self, c) -> None:
        self.lib.fmi2FreeInstance(c)


def unzip(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


def raw_motor(fmus_dir, tmp_path_factory) -> RawHost:
    fmu = fmus_dir / "DCMotor.fmu"
    return RawHost(unzip(fmu, tmp_path_factory.mktemp("raw motor")), "DCMotor",
                   read_model_description(str(fmu)).guid)


@pytest.fixture(scope="module")
def motor(kind_fmus_dir, tmp_path_factory):
    """The DCMotor binary of the kind under test (pythonfmu behind the shim, or native)."""
    return raw_motor(kind_fmus_dir, tmp_path_factory)


@pytest.fixture(scope="module")
def python_motor(fmus_dir, tmp_path_factory):
    """The DCMotor binary of the pythonfmu kind: the status shim in front of pythonfmu."""
    return raw_motor(fmus_dir, tmp_path_factory)


# ------------------------------------------------------------------ fmi2Instantiate arguments
@pytest.mark.parametrize("kwargs, words", [
    ({"name": None}, "instanceName = NULL: expected a non-empty string"),
    ({"name": b""}, 'instanceName = "": expected a non-empty string'),
    ({"fmu_type": MODEL_EXCHANGE}, "fmuType = 0: expected fmi2CoSimulation (1)"),
    ({"guid": b"{not-the-guid}"}, "fmuGUID = {not-the-guid}: expected"),
])
def test_bad_instantiate_arguments_are_refused_with_a_message(motor, kwargs, words):
    motor.messages.clear()
    assert motor.instantiate(**kwargs) is None
    assert any(status == ERROR and words in text for status, text in motor.messages), motor.messages


@pytest.mark.parametrize("kwargs, words", [
    ({"resources": b"http://example.com/resources"}, "expected a file URI of the FMU's resources"),
    ({"resources": b"file:///no/such/folder"}, "/no/such/folder is not this FMU's resources folder"),
    ({"resources": b"file:///tmp/%zz"}, "expected a file URI"),
])
def test_a_bad_resource_location_is_refused_by_the_pythonfmu_kind(python_motor, kwargs, words):
    """pythonfmu runs the Python code in the resources folder; the native kind needs none."""
    python_motor.messages.clear()
    assert python_motor.instantiate(**kwargs) is None
    assert any(status == ERROR and words in text for status, text in python_motor.messages)


def test_a_null_resource_location_is_refused_by_the_pythonfmu_kind(python_motor):
    python_motor.messages.clear()
    c = python_motor.lib.fmi2Instantiate(b"raw", CO_SIMULATION, python_motor.guid, None,
                                         C.byref(python_motor.callbacks), 0, 1)
    assert not c and any("fmuResourceLocation = NULL" in t for _, t in python_motor.messages)


def test_the_native_kind_needs_no_resource_location(native_fmus_dir, tmp_path_factory):
    host = raw_motor(native_fmus_dir, tmp_path_factory)
    for resources in (None, b"http://example.com/nothing"):
        c = host.lib.fmi2Instantiate(b"raw", CO_SIMULATION, host.guid, resources,
                                     C.byref(host.callbacks), 0, 1)
        assert c, host.messages
        c = C.c_void_p(c)
        assert host.initialize(c) == [OK, OK, OK] and host.step(c, 0.0, 0.01) == OK
        host.free(c)


def test_every_form_of_a_file_uri_is_accepted(fmus_dir, tmp_path):
    fmu = fmus_dir / "DCMotor.fmu"
    d = unzip(fmu, tmp_path / "a folder with spaces %41")
    host = RawHost(d, "DCMotor", read_model_description(str(fmu)).guid)
    uri = (d / "resources").as_uri()                             # file:///...%20...%2541
    encoded = uri[len("file://"):]
    for uri in (uri, "file:" + encoded, "file://localhost" + encoded,   # file:/..., localhost
                str(d / "resources"), uri + "/"):                         # a plain path; a slash
        c = host.instantiate(resources=uri.encode())
        assert c is not None, (uri, host.messages)
        assert host.initialize(c) == [OK, OK, OK] and host.step(c, 0.0, 0.01) == OK
        host.free(c)


# ------------------------------------------------------------------ FMU state buffers
def test_fmu_state_free_twice_and_reuse_are_safe(motor):
    c = motor.instantiate()
    motor.initialize(c)
    state = C.c_void_p()
    assert motor.lib.fmi2GetFMUstate(c, C.byref(state)) == OK and state.value
    assert motor.lib.fmi2GetFMUstate(c, C.byref(state)) == OK and state.value   # update in place
    assert motor.lib.fmi2FreeFMUstate(c, C.byref(state)) == OK
    assert state.value is None                                  # the standard asks for NULL
    assert motor.lib.fmi2FreeFMUstate(c, C.byref(state)) == OK  # so a second free is harmless
    assert motor.step(c, 0.0, 0.01) == OK
    motor.free(c)


def test_serialize_gets_exactly_the_state_size(motor):
    c = motor.instantiate()
    motor.initialize(c)
    state, size = C.c_void_p(), C.c_size_t()
    motor.lib.fmi2GetFMUstate(c, C.byref(state))
    assert motor.lib.fmi2SerializedFMUstateSize(c, state, C.byref(size)) == OK and size.value > 100
    n = size.value
    big = (C.c_char * (n + 4096))(*([b"\xab"] * (n + 4096)))
    assert motor.lib.fmi2SerializeFMUstate(c, state, big, C.c_size_t(n + 4096)) == OK
    assert big.raw[n:] == b"\xab" * 4096                        # nothing written past the state
    motor.messages.clear()
    small = (C.c_char * 8)()
    assert motor.lib.fmi2SerializeFMUstate(c, state, small, C.c_size_t(8)) == ERROR
    assert any(f"size = 8: expected at least {n} bytes" in t for _, t in motor.messages)
    restored = C.c_void_p()
    assert motor.lib.fmi2DeSerializeFMUstate(c, big, C.c_size_t(n), C.byref(restored)) == OK
    assert motor.lib.fmi2SetFMUstate(c, restored) == OK
    motor.free(c)


@pytest.mark.parametrize("data", [b"\x00" * 8, b"cos\nsystem\n(S'echo %s%s%n'\ntR.",
                                  b"c%s%s%n\nx\n.", b"\x80\x04K\x05."])
def test_bytes_that_are_no_state_are_refused_by_setFMUstate(motor, data):
    """Not fmi2Fatal: the instance stays usable. (The second pickle would run a shell command if
    it were unpickled by something that accepts any global: it is refused before that.)"""
    c = motor.instantiate()
    motor.initialize(c)
    buf = C.create_string_buffer(data, len(data))
    state = C.c_void_p()
    motor.messages.clear()
    status = motor.lib.fmi2DeSerializeFMUstate(c, buf, C.c_size_t(len(data)), C.byref(state))
    if status == OK:        # the pythonfmu kind: refused when set
        motor.messages.clear()
        assert motor.lib.fmi2SetFMUstate(c, state) == ERROR
    else:                   # the native kind: refused at once
        assert status == ERROR
    assert any("not a serialised state of this FMU" in t for _, t in motor.messages)
    assert motor.step(c, 0.0, 0.01) == OK                       # nothing changed, goes on
    motor.free(c)


# ------------------------------------------------------------------ logger re-entry
def test_a_call_from_inside_the_logger_does_not_hide_the_outer_error(motor):
    c = motor.instantiate()
    motor.initialize(c)
    vr = (C.c_uint * 1)(next(i for i, v in enumerate(INTERFACES["DCMotor"]) if v.name == "omega"))
    value = (C.c_double * 1)()
    inner_statuses, entered = [], []

    def call_back_once():   # pythonfmu hands its queued messages over again on re-entry
        if not entered:
            entered.append(True)
            inner_statuses.append(motor.lib.fmi2GetReal(c, vr, 1, value))

    motor.messages.clear()
    motor.hook = call_back_once
    try:
        assert motor.step(c, 0.5, 0.01) == ERROR                # wrong time: refused
    finally:
        motor.hook = None
    assert inner_statuses == [OK]                               # the host's own call worked
    assert motor.step(c, 0.0, 0.01) == OK
    motor.free(c)


# ------------------------------------------------------------------ a faulty pythonfmu FMU
@pytest.fixture(scope="module")
def shimmed_faulty_dir(faulty_fmu, tmp_path_factory):
    path = tmp_path_factory.mktemp("faulty shim") / "FaultyPlant.fmu"
    shutil.copy(faulty_fmu, path)
    add_status_shim(path)
    return unzip(path, path.parent / "unzipped"), read_model_description(str(path)).guid


RAW_SCRIPT = textwrap.dedent('''
    import ctypes as C, json, sys
    sys.path.insert(0, sys.argv[1])
    from test_shim_raw import RawHost
    from pathlib import Path
    host = RawHost(Path(sys.argv[2]), "FaultyPlant", sys.argv[3])
    out = {}
    c = host.instantiate()
    out["instantiated"] = c is not None
    if c is not None:
        out["init"] = host.initialize(c)
        mode = (C.c_uint * 1)(3), (C.c_int * 1)(int(sys.argv[4]))
        out["reset"] = host.lib.fmi2Reset(c)
        host.initialize(c)
        host.lib.fmi2SetInteger(c, mode[0], 1, mode[1])
        fail_at = (C.c_uint * 1)(2), (C.c_double * 1)(0.0)
        host.lib.fmi2SetReal(c, fail_at[0], 1, fail_at[1])
        out["step"] = host.step(c, 0.0, 0.01)
        host.free(c)
    out["messages"] = [[s, t] for s, t in host.messages]
    out["unsafe"] = host.unsafe
    print(json.dumps(out))
''')


def run_raw(shimmed_faulty_dir, mode, env=None):
    d, guid = shimmed_faulty_dir
    run = subprocess.run([sys.executable, "-c", RAW_SCRIPT, str(Path(__file__).parent), str(d), guid,
                          str(mode)], capture_output=True, text=True, timeout=120,
                         env={**os.environ, **(env or {})})
    assert run.returncode == 0, run.stderr[-2000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_printf_directives_in_a_python_exception_reach_the_host_verbatim(shimmed_faulty_dir):
    """pythonfmu passes an exception's text as a printf format: '%s%s%n' there crashed the
    host when formatted. The shim passes it on as text."""
    out = run_raw(shimmed_faulty_dir, 6)
    assert out["step"] == FATAL and out["unsafe"] == 0, out
    assert any("injected exception 100% %s%s%n%d at t = 0.0" in t for _, t in out["messages"]), out


def test_an_error_logged_in_the_slaves_init_fails_instantiate(shimmed_faulty_dir):
    """pythonfmu hands over what __init__ logged only at its next call: without the shim's
    flush, the error would fail the host's next, innocent call."""
    out = run_raw(shimmed_faulty_dir, 0, {"FAULTY_INIT_ERROR": "bad configuration"})
    assert out["instantiated"] is False
    assert any(s == ERROR and "injected init error: bad configuration" in t
               for s, t in out["messages"])
    clean = run_raw(shimmed_faulty_dir, 0)
    assert clean["instantiated"] and clean["init"] == [OK, OK, OK] and clean["reset"] == OK
