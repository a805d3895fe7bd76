"""The plan of a run, compiled from a scenario and model descriptions alone (no FMU loaded)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from cosim.fmu import FMUFile
from cosim.plan import INTERVAL, TIME, compile_plan
from cosim.scenario import ScenarioError, load, validate


@dataclass(frozen=True)
class Var:
    value_reference: int
    type: str
    causality: str
    start: object = None


def table(**vars_):
    """name=(type, causality[, start]) -> {name: Var}, value references in order."""
    return {n: Var(vr, *spec) for vr, (n, spec) in enumerate(vars_.items())}


EMC = table(y=("Real", "input", 0.0), r=("Real", "input", 0.0), y_valid=("Boolean", "input", True),
            u=("Real", "output"), y_m=("Real", "output"), e_m=("Real", "output"),
            y_bar=("Real", "output"), u_trk=("Real", "output"), n_lost=("Integer", "output"),
            saturated=("Integer", "output"))
MOTOR = table(V=("Real", "input", 0.0), sample=("Boolean", "input", True),
              omega=("Real", "output"), omega_meas=("Real", "output"), counts=("Integer", "output"))


def plan_of(overrides=(), extra=()):
    sc = load("motor_emc", ["output.record=[]", *overrides])
    return sc, compile_plan(sc, {"ctrl": EMC, "motor": MOTOR})


def test_columns_are_time_interval_plant_outputs_then_the_rest():
    sc, p = plan_of()
    assert p.columns[:3] == ("time", "interval", "motor.omega_meas")
    assert p.columns.index("ctrl.u") > p.columns.index("motor.omega_meas")
    assert {"ctrl.y", "ctrl.r", "ctrl.y_valid", "motor.V", "ctrl.y.lost", "motor.V.lost",
            "motor.V.delay"} <= set(p.columns)
    assert len(set(p.columns)) == len(p.columns)
    assert p.pre[:2] == (TIME, INTERVAL) and len(p.pre) + len(p.post) == len(p.columns)


def test_every_batch_is_one_type_at_contiguous_slots():
    _, p = plan_of(["output.record=[\"ctrl.n_lost\", \"ctrl.saturated\", \"ctrl.y_m\"]"])
    for inst in p.instances:
        for b in inst.reads + inst.writes:
            assert b.stop - b.start == len(b.names) == len(b.vrs)
            table_ = EMC if inst.name == "ctrl" else MOTOR
            assert {table_[n].type for n in b.names} == {b.type}
            assert [p.slots[f"{inst.name}.{n}"] for n in b.names] == list(range(b.start, b.stop))
            assert [table_[n].value_reference for n in b.names] == list(b.vrs)
    ctrl = next(i for i in p.instances if i.name == "ctrl")
    assert [b.type for b in ctrl.reads] == ["Real", "Integer"]
    assert [b.type for b in ctrl.writes] == ["Real", "Boolean"]


def test_an_ideal_actuator_link_is_direct_and_a_delayed_one_is_queued():
    _, p = plan_of()
    cmd = next(lk for lk in p.links if lk.kind == "actuator")
    motor = next(i for i in p.instances if i.name == "motor")
    assert cmd.direct and not motor.queued and motor.held_direct == motor.held
    assert any(b.names == ("V",) for b in motor.writes)
    _, p = plan_of(["network.actuator.delay.kind=fixed", "network.actuator.delay.value=0.005"])
    cmd = next(lk for lk in p.links if lk.kind == "actuator")
    motor = next(i for i in p.instances if i.name == "motor")
    ctrl = next(i for i in p.instances if i.name == "ctrl")
    assert not cmd.direct and cmd.delayed and motor.queued and not motor.held_direct
    assert ctrl.commands == (cmd.index,) and not any("V" in b.names for b in motor.writes)
    _, p = plan_of(["master.ordering=jacobi"])
    assert not p.gauss_seidel and not any(lk.direct for lk in p.links)


def test_a_delayed_measurement_makes_the_command_queued_too():
    _, p = plan_of(["network.sensor.delay.kind=fixed", "network.sensor.delay.value=0.004"])
    sensor = next(lk for lk in p.links if lk.kind == "sensor")
    assert sensor.delayed and "ctrl.y.delay" in p.columns
    assert not next(lk for lk in p.links if lk.kind == "actuator").direct


def test_starts_flags_and_model_error_validity():
    sc, p = plan_of(["network.sensor.loss.kind=bernoulli", "network.sensor.loss.p=0.1"])
    ctrl = next(i for i in p.instances if i.name == "ctrl")
    starts = dict(ctrl.starts)
    assert starts[p.slots["ctrl.y_valid"]] == 1 and starts[p.slots["ctrl.y"]] == 0.0
    assert p.flag_of_error == {"ctrl.e_m": "ctrl.y.lost"}
    sensor = next(lk for lk in p.links if lk.kind == "sensor")
    assert sensor.lossy and sensor.valid == p.slots["ctrl.y_valid"]
    assert next(i for i in p.instances if i.name == "motor").substep_flag == MOTOR["sample"].value_reference


def test_the_plan_of_the_real_fmus_matches(fmus_dir):
    """The same plan from the FMUs' own model descriptions (as the master compiles it)."""
    sc = load("robot_emc")
    files = {i.name: FMUFile(fmus_dir / f"{i.fmu}.fmu") for i in sc.instances}
    try:
        p = compile_plan(sc, {n: f.variables for n, f in files.items()})
    finally:
        for f in files.values():
            f.close()
    assert [i.name for i in p.instances] == [i.name for i in sc.instances]
    assert len(p.controllers) == 2 and len(p.plants) == 1
    assert set(sc.record) <= set(p.columns)


def test_a_flag_input_driven_by_a_signal_is_refused():
    sc = load("motor_emc", ["output.record=[]"])
    raw = sc.raw
    raw["signals"].append({"kind": "constant", "to": "motor.sample", "value": 1.0})
    sc = validate(raw, sc.file)
    with pytest.raises(ScenarioError, match="substep_flag: the flag input is already driven"):
        compile_plan(sc, {"ctrl": EMC, "motor": MOTOR})


def test_a_string_variable_cannot_be_exchanged_and_the_error_names_file_and_key():
    sc = load("motor_emc", ['output.record=["ctrl.label"]'])
    ctrl = dict(EMC, label=Var(len(EMC), "String", "output"))
    with pytest.raises(ScenarioError) as info:
        compile_plan(sc, {"ctrl": ctrl, "motor": MOTOR})
    assert info.value.file == str(sc.file) and str(sc.file)
    assert info.value.key == "instances.ctrl"
    assert "type String cannot be exchanged (label)" in info.value.problem
