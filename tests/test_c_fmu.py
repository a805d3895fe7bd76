"""The C fault-injection FMU (tests/fmus/c/errorplant.c) on its own, through fmpy's FMU2Slave:
the plant, each injected fault, the master checks, the GUID check, the FMU state."""

from __future__ import annotations

import math
import shutil
import zipfile
from ctypes import byref

import fmpy
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy
from fmpy.validation import validate_fmu

from tests.fmus.c.build import GUID, build_error_plant

TAU, KV = 0.036, 1.4067
VR = {"V": 0, "omega_meas": 1, "fail_at": 2, "mode": 3, "max_step": 4, "tau": 5, "k_v": 6}
LAST_SUCCESSFUL_TIME, DO_STEP_STATUS = 2, 0   # fmi2StatusKind
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3


def _build(tmp_path_factory, name, **kw):
    if shutil.which("gcc") is None:
        pytest.fail("gcc is not on PATH: the C FMU tests need it (it is on the dev machine and in CI)")
    return build_error_plant(tmp_path_factory.mktemp(name), **kw)


@pytest.fixture(scope="module")
def error_plant(tmp_path_factory):
    return _build(tmp_path_factory, "errorplant")


@pytest.fixture(scope="module")
def unzipped(error_plant, tmp_path_factory):
    return fmpy.extract(str(error_plant), str(tmp_path_factory.mktemp("errorplant_unzipped")))


class Plant:
    """One instantiated ErrorPlant with its log captured."""

    def __init__(self, unzip_dir, guid=GUID, kind=FMU2Slave, instantiate=True):
        self.log: list[tuple[int, str]] = []

        def logger(env, instance, status, category, message):
            self.log.append((status, message.decode()))

        self._logger = logger                     # the ctypes callback must outlive the instance
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        addLoggerProxy(byref(self.callbacks))
        self.fmu = kind(guid=guid, unzipDirectory=unzip_dir, modelIdentifier="ErrorPlant",
                        instanceName="plant")
        if instantiate:
            self.instantiate()

    def instantiate(self):
        self.fmu.instantiate(callbacks=self.callbacks)

    def start(self, stop_time=None, **params):
        self.fmu.setupExperiment(startTime=0.0, stopTime=stop_time)
        self.fmu.enterInitializationMode()
        self.set(**params)
        self.fmu.exitInitializationMode()
        return self

    def set(self, **params):
        for name, value in params.items():
            setter = self.fmu.setInteger if name == "mode" else self.fmu.setReal
            setter([VR[name]], [value])

    def omega(self):
        return self.fmu.getReal([VR["omega_meas"]])[0]

    def step(self, t, h):
        self.fmu.doStep(t, h)
        return t + h

    def failing_step(self, t, h):
        """doStep that must fail: its status."""
        with pytest.raises(FMICallException) as info:
            self.fmu.doStep(t, h)
        assert info.value.function == "fmi2DoStep"
        return info.value.status

    def messages(self, status):
        return [m for s, m in self.log if s == status]


@pytest.fixture
def plant(unzipped):
    plants = []

    def make(**params):
        p = Plant(unzipped)
        plants.append(p)
        return p.start(**params)

    yield make
    for p in plants:
        p.fmu.freeInstance()


def closed_form(t, V, omega0=0.0, tau=TAU, kv=KV):
    return V / kv + (omega0 - V / kv) * math.exp(-t / tau)


# ------------------------------------------------------------------ the FMU file

def test_valid_fmu(error_plant):
    assert validate_fmu(str(error_plant)) == []
    md = read_model_description(str(error_plant))
    assert md.guid == GUID
    cs = md.coSimulation
    assert cs.modelIdentifier == "ErrorPlant"
    assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate
    assert {v.name: v.valueReference for v in md.modelVariables} == VR
    assert [u.variable.name for u in md.outputs] == ["omega_meas"]
    assert f"binaries/{fmpy.platform}/ErrorPlant{fmpy.sharedLibraryExtension}" in \
        zipfile.ZipFile(error_plant).namelist()


def test_build_variants(tmp_path):
    me = build_error_plant(tmp_path / "me", model_exchange_only=True)
    md = read_model_description(str(me))
    assert md.coSimulation is None and md.modelExchange.modelIdentifier == "ErrorPlant"
    nobin = build_error_plant(tmp_path / "nobin", drop_binary=True)
    assert zipfile.ZipFile(nobin).namelist() == ["modelDescription.xml"]
    wrong = build_error_plant(tmp_path / "wrong", md_guid="{not-the-compiled-one}")
    assert read_model_description(str(wrong)).guid == "{not-the-compiled-one}"


def test_compile_error_is_reported(tmp_path, monkeypatch):
    import tests.fmus.c.build as build

    bad = tmp_path / "bad.c"
    bad.write_text("this is not C;\n")
    monkeypatch.setattr(build, "SOURCE", bad)
    with pytest.raises(RuntimeError, match=r"compiling bad\.c failed(.|\n)*error"):
        build.build_error_plant(tmp_path / "out")


# ------------------------------------------------------------------ the plant

def test_plant_is_exact_over_irregular_steps(plant):
    p = plant(V=3.0)
    assert p.omega() == 0.0
    t = 0.0
    for h in [0.01, 0.027, 0.0031, 1e-6, 0.15, 0.013, 0.5, 2e-4]:
        t = p.step(t, h)
        assert p.omega() == pytest.approx(closed_form(t, 3.0), rel=1e-12, abs=1e-15)
    # a new input: the step response from where the plant is
    omega0, t0 = p.omega(), t
    p.set(V=-2.0)
    for h in [0.02, 0.011, 0.3]:
        t = p.step(t, h)
        assert p.omega() == pytest.approx(closed_form(t - t0, -2.0, omega0), rel=1e-12)


def test_fmpy_simulate_fmu_runs_it(error_plant):
    """A third-party master (fmpy's own) runs the valid FMU to its end."""
    result = fmpy.simulate_fmu(str(error_plant), start_values={"V": 2.0}, stop_time=0.2,
                               output_interval=0.013)
    assert result["time"][-1] == pytest.approx(0.2)
    assert result["omega_meas"][-1] == pytest.approx(closed_form(0.2, 2.0), rel=1e-9)


def test_tau_and_kv_are_fixed_parameters(plant):
    p = plant(V=1.0, tau=0.05, k_v=2.0)
    p.step(0.0, 0.04)
    assert p.omega() == pytest.approx(closed_form(0.04, 1.0, tau=0.05, kv=2.0), rel=1e-12)
    with pytest.raises(FMICallException) as info:
        p.set(tau=0.1)                   # fixed: not in step mode
    assert info.value.status == ERROR
    assert any("fixed parameter" in m for m in p.messages(ERROR))


# ------------------------------------------------------------------ the faults

def test_mode_1_returns_fmi2Error_at_fail_at(plant):
    p = plant(V=1.0, mode=1, fail_at=0.05)
    t = p.step(p.step(0.0, 0.02), 0.02)           # to 0.04: fine
    omega = p.omega()
    assert p.failing_step(t, 0.02) == ERROR       # 0.04 -> 0.06 crosses fail_at
    assert "injected fmi2Error at t = 0.04" in p.messages(ERROR)
    assert p.omega() == omega                     # nothing computed
    assert p.fmu.getRealStatus(LAST_SUCCESSFUL_TIME) == pytest.approx(0.04)
    # the instance is now in the error state: no more steps, even short ones
    assert p.failing_step(t, 0.005) == ERROR
    assert "fmi2DoStep: not allowed in the error state" in p.messages(ERROR)
    p.fmu.reset()                                 # back to the start values
    p.start(V=1.0)
    p.step(0.0, 0.1)
    assert p.omega() == pytest.approx(closed_form(0.1, 1.0), rel=1e-12)


def test_mode_2_discards_with_last_successful_time(plant):
    p = plant(V=2.0, mode=2, fail_at=0.05)
    t = p.step(0.0, 0.03)
    assert p.failing_step(t, 0.04) == DISCARD
    assert p.fmu.getRealStatus(LAST_SUCCESSFUL_TIME) == pytest.approx(0.05, rel=1e-15)
    assert p.fmu.getStatus(DO_STEP_STATUS) == DISCARD
    assert p.omega() == pytest.approx(closed_form(0.05, 2.0), rel=1e-12)  # integrated to fail_at
    assert any("injected fmi2Discard" in m for m in p.messages(WARNING))
    assert p.messages(ERROR) == []
    # the slave is at 0.05 now: a step from 0.03 is the master's mistake
    assert p.failing_step(0.03, 0.01) == ERROR
    assert any("expected 0.05" in m for m in p.messages(ERROR))


def test_mode_2_from_fail_at_on_discards_at_once(plant):
    p = plant(V=2.0, mode=2, fail_at=0.05)
    p.step(0.0, 0.05)                               # ends exactly at fail_at: fine
    omega = p.omega()
    assert p.failing_step(0.05, 0.01) == DISCARD    # nothing left to compute
    assert p.fmu.getRealStatus(LAST_SUCCESSFUL_TIME) == 0.05
    assert p.omega() == omega


def test_mode_3_discards_long_steps_and_accepts_short_ones(plant):
    p = plant(V=1.0, mode=3, max_step=0.01)
    assert p.failing_step(0.0, 0.02) == DISCARD
    assert p.fmu.getRealStatus(LAST_SUCCESSFUL_TIME) == 0.0
    assert p.omega() == 0.0
    assert any("max_step" in m for m in p.messages(WARNING))
    t = p.step(p.step(0.0, 0.01), 0.01)           # the retry with halved steps
    assert p.omega() == pytest.approx(closed_form(0.02, 1.0), rel=1e-12)
    assert p.failing_step(t, 0.0100001) == DISCARD
    assert p.fmu.getRealStatus(LAST_SUCCESSFUL_TIME) == pytest.approx(0.02)
    p.step(t, 0.004)
    assert p.fmu.getRealStatus(LAST_SUCCESSFUL_TIME) == pytest.approx(0.024)


def test_mode_4_gives_nan(plant):
    p = plant(V=1.0, mode=4, fail_at=0.05)
    t = p.step(0.0, 0.05)
    assert math.isfinite(p.omega())
    p.step(t, 0.01)                               # fmi2OK
    assert math.isnan(p.omega())
    assert p.fmu.getStatus(DO_STEP_STATUS) == OK


# ------------------------------------------------------------------ checks of the master

def test_wrong_communication_point_is_an_error(plant):
    p = plant(V=1.0)
    t = p.step(0.0, 0.01)
    assert p.failing_step(0.02, 0.01) == ERROR    # skips [0.01, 0.02]
    assert any("currentCommunicationPoint = 0.02" in m and "expected 0.01" in m
               for m in p.messages(ERROR))
    assert p.failing_step(t, 0.01) == ERROR       # after fmi2Error: no more steps
    assert "fmi2DoStep: not allowed in the error state" in p.messages(ERROR)


def test_repeating_a_step_without_set_fmu_state_is_an_error(plant):
    p = plant(V=1.0)
    p.step(p.step(0.0, 0.01), 0.01)
    assert p.failing_step(0.01, 0.01) == ERROR
    assert any("expected 0.02" in m for m in p.messages(ERROR))


def test_communication_point_tolerance(plant):
    p = plant(V=1.0)
    t = p.step(0.0, 0.1)
    p.step(t * (1 + 1e-12), 0.1)                  # rounding of the master's own sum: fine
    assert p.failing_step(0.2 + 1e-6, 0.1) == ERROR


@pytest.mark.parametrize("h", [0.0, -0.01, math.nan, math.inf])
def test_step_size_must_be_positive(plant, h):
    p = plant()
    assert p.failing_step(0.0, h) == ERROR
    assert any("the step size must be > 0" in m for m in p.messages(ERROR))


def test_no_step_past_stop_time(plant):
    p = plant(stop_time=0.05)
    p.step(0.0, 0.05)
    assert p.failing_step(0.05, 0.01) == ERROR
    assert any("past stopTime" in m for m in p.messages(ERROR))


def test_calling_sequence_is_checked(unzipped):
    p = Plant(unzipped)
    try:
        p.fmu.setupExperiment(startTime=0.0)
        assert p.failing_step(0.0, 0.01) == ERROR  # not initialized
        assert any("not allowed in the instantiated state" in m for m in p.messages(ERROR))
        with pytest.raises(FMICallException):
            p.fmu.setReal([VR["omega_meas"]], [1.0])   # an output
        with pytest.raises(FMICallException):
            p.fmu.getReal([99])
        with pytest.raises(FMICallException):
            p.fmu.setInteger([VR["mode"]], [7])
    finally:
        p.fmu.freeInstance()


def test_wrong_guid_fails_to_instantiate(tmp_path_factory):
    fmu = _build(tmp_path_factory, "wrong_guid", md_guid="{00000000-0000-0000-0000-000000000000}")
    unzip_dir = fmpy.extract(str(fmu), str(tmp_path_factory.mktemp("wrong_guid_unzipped")))
    md = read_model_description(str(fmu))
    p = Plant(unzip_dir, guid=md.guid, instantiate=False)
    with pytest.raises(Exception, match="Failed to instantiate"):   # fmi2Instantiate gave NULL
        p.instantiate()
    p.fmu.freeLibrary()
    assert any("wrong GUID '{00000000-0000-0000-0000-000000000000}'" in m and GUID in m
               for m in p.messages(ERROR))


def test_model_exchange_is_rejected(unzipped):
    p = Plant(unzipped, kind=FMU2Model, instantiate=False)
    with pytest.raises(Exception, match="Failed to instantiate"):
        p.instantiate()
    p.fmu.freeLibrary()
    assert any("Co-Simulation only" in m for m in p.messages(ERROR))


# ------------------------------------------------------------------ FMU state

def test_get_set_fmu_state_round_trip(plant):
    p = plant(V=1.5)
    t = p.step(p.step(0.0, 0.01), 0.02)
    state = p.fmu.getFMUstate()
    omega_then = p.omega()
    t_end = p.step(p.step(t, 0.05), 0.013)
    omega_end = p.omega()
    p.set(V=-3.0)

    p.fmu.setFMUstate(state)                      # back to t = 0.03, V = 1.5
    assert p.omega() == omega_then
    assert p.fmu.getReal([VR["V"]]) == [1.5]
    assert p.fmu.getRealStatus(LAST_SUCCESSFUL_TIME) == pytest.approx(0.03)
    assert p.failing_step(t_end, 0.01) == ERROR   # the slave is at 0.03 again...
    p.fmu.setFMUstate(state)                      # ...and the state is still usable
    assert p.step(p.step(t, 0.05), 0.013) == t_end
    assert p.omega() == omega_end                 # bit for bit

    with pytest.raises(FMICallException):
        p.fmu.serializeFMUstate(state)            # canSerializeFMUstate = false
    p.fmu.freeFMUstate(state)
    assert not state                              # NULL again
    with pytest.raises(FMICallException):
        p.fmu.setFMUstate(state)


def test_fmu_state_recovers_from_fmi2Error(plant):
    p = plant(V=1.0, mode=1, fail_at=0.05)
    t = p.step(0.0, 0.04)
    state = p.fmu.getFMUstate()
    assert p.failing_step(t, 0.02) == ERROR
    with pytest.raises(FMICallException):
        p.fmu.getFMUstate()                       # not in the error state
    p.fmu.setFMUstate(state)
    p.step(t, 0.01)                               # to 0.05 = fail_at: fine again
    assert p.omega() == pytest.approx(closed_form(0.05, 1.0), rel=1e-12)
    p.fmu.freeFMUstate(state)
