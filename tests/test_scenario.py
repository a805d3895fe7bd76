"""Scenario files: validation errors name the file, the key and the problem; overrides."""

from __future__ import annotations

import pytest

from cosim.master import System, run_scenario
from cosim.scenario import ScenarioError, apply_override, bundled, load, parse_override


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def base_text():
    return load("motor_emc").file.read_text()


def test_bundled_scenarios_load():
    names = set(bundled())
    assert {"motor_emc", "motor_pi", "robot_emc"} <= names
    for name in names:
        sc = load(name)
        assert sc.duration > 0 and isinstance(sc.seed, int) and sc.timing.kind in ("fixed", "uniform", "replay")
        assert sc.description


@pytest.mark.parametrize("edit, key, problem", [
    (lambda s: s.replace("duration = 10.0", "duration = -1.0"), "duration", "expected a number > 0"),
    (lambda s: s.replace("duration = 10.0", 'duration = "ten"'), "duration", "expected a number, got a string"),
    (lambda s: s.replace("duration = 10.0\n", ""), "duration", "missing (required)"),
    (lambda s: s.replace("seed = 1", "seed = 1.5"), "seed", "expected an integer"),
    (lambda s: s.replace("seed = 1", "seed = 1\ncolour = 3"), "colour", "unknown key"),
    (lambda s: s.replace('kind = "uniform"', 'kind = "poisson"'), "timing.kind", "expected one of fixed, uniform, replay"),
    (lambda s: s.replace("max = 0.03", "max = 0.005"), "timing.max", "expected >= timing.min"),
    (lambda s: s.replace('ordering = "gauss-seidel"', 'ordering = "random"'), "master.ordering", "expected one of"),
    (lambda s: s.replace('from = "motor.omega_meas"', 'from = "motr.omega_meas"'), "connections[0].from", "no instance 'motr'"),
    (lambda s: s.replace('link = "sensor"', 'link = "radio"'), "connections[0].link", "expected one of sensor, actuator"),
    (lambda s: s.replace('role = "plant"', 'role = "motor"'), "instances.motor.role", "expected one of controller, plant"),
    (lambda s: s.replace("steps = [[0.0, 6.0], [5.0, -4.0]]", "steps = [[5.0, 6.0], [1.0, -4.0]]"),
     "signals[0].steps[1]", "times must increase"),
    (lambda s: s.replace('[network.sensor.loss]\nkind = "none"', '[network.sensor.loss]\nkind = "bernoulli"\np = 1.5'),
     "network.sensor.loss.p", "expected a number <= 1.0"),
    (lambda s: s.replace("noise_std = 0.0", 'noise_std = "x"'), "instances.motor.parameters.noise_std", "expected a number or boolean"),
    (lambda s: s + '\n[[signals]]\nkind = "constant"\nto = "ctrl.r"\nvalue = 1.0\n', "signals[1]", "already driven"),
])
def test_bad_scenarios_name_file_key_and_problem(tmp_path, edit, key, problem):
    text = edit(base_text())
    assert text != base_text()
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        load(path)
    assert err.value.key == key
    assert problem in err.value.problem
    assert str(path) in str(err.value)


def test_not_toml_and_missing_files(tmp_path):
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load(write(tmp_path, "duration = = 3"))
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match="no bundled scenario of that name"):
        load("motor_emcc")


def test_overrides_by_dotted_path():
    sc = load("motor_emc", ["timing.max=0.15", "duration=5", "instances.ctrl.parameters.exact_discretization=true",
                            'description="changed"', "network.actuator.delay.kind=fixed",
                            "network.actuator.delay.value=0.004"])
    assert (sc.timing.max, sc.duration, sc.description) == (0.15, 5.0, "changed")
    assert sc.instance("ctrl").parameters["exact_discretization"] is True
    assert sc.network["actuator"].delay.value == 0.004


def test_override_matches_keys_that_contain_dots():
    data = {"instances": {"robot": {"parameters": {"left.tau_m": 0.03}}}}
    apply_override(data, "instances.robot.parameters.left.tau_m", 0.05)
    assert data["instances"]["robot"]["parameters"] == {"left.tau_m": 0.05}
    data = {"connections": [{"link": "sensor"}]}
    apply_override(data, "connections.0.link", "actuator")
    assert data["connections"][0]["link"] == "actuator"
    with pytest.raises(ScenarioError, match="not an index"):
        apply_override(data, "connections.3.link", "x")


def test_override_values_are_read_as_toml():
    assert parse_override("a.b=0.15") == ("a.b", 0.15)
    assert parse_override("flag=true") == ("flag", True)
    assert parse_override("x=[1, 2]") == ("x", [1, 2])
    assert parse_override("name=motor") == ("name", "motor")
    with pytest.raises(ScenarioError, match="expected key=value"):
        parse_override("timing.max")


def test_override_of_an_unknown_key_is_an_error():
    with pytest.raises(ScenarioError, match="timing.mx: unknown key"):
        load("motor_emc", ["timing.mx=0.15"])


@pytest.mark.parametrize("edit, key, problem", [
    (lambda s: s.replace('from = "motor.omega_meas"', 'from = "motor.speed"'), "connections[0].from", "no such variable"),
    (lambda s: s.replace('to = "ctrl.y"\n', 'to = "ctrl.u"\n'), "connections[0].to", "is an output, expected an input"),
    (lambda s: s.replace('to = "ctrl.y"\n', 'to = "ctrl.y_valid"\n').replace('valid = "ctrl.y_valid"\n', ""),
     "connections[0]", "type mismatch: motor.omega_meas is Real, ctrl.y_valid is Boolean"),
    (lambda s: s.replace("noise_std = 0.0", "noise = 0.0"), "instances.motor.parameters.noise", "has no variable"),
    (lambda s: s.replace("noise_std = 0.0", "omega = 0.0"), "instances.motor.parameters.omega", "not a parameter"),
    (lambda s: s.replace("exact_discretization = false", "exact_discretization = 1"),
     "instances.ctrl.parameters.exact_discretization", "is Boolean"),
    (lambda s: s.replace('"ctrl.u_bar", ', '"ctrl.u_barr", '), "output.record", "no such variable"),
])
def test_unknown_fmu_variables_are_caught_before_the_first_step(tmp_path, fmus_dir, edit, key, problem):
    path = write(tmp_path, edit(base_text()))
    sc = load(path)
    with pytest.raises(ScenarioError) as err:
        run_scenario(sc, tmp_path / "out", plots=False, fmu_dir=fmus_dir)
    assert (err.value.key, problem in err.value.problem) == (key, True), str(err.value)
    assert not (tmp_path / "out" / "results.csv").exists()


def test_a_missing_fmu_file_is_named(tmp_path, fmus_dir):
    path = write(tmp_path, base_text().replace('fmu = "DCMotor"', 'fmu = "nowhere/Motor.fmu"'))
    with pytest.raises(ScenarioError, match="instances.motor.fmu: .*no such FMU file"):
        System(load(path), fmus_dir)


def test_fmus_missing_from_the_fmu_dir_are_built(tmp_path):
    sc = load("motor_emc", ["duration=0.2"])
    result = run_scenario(sc, tmp_path / "out", plots=False, fmu_dir=tmp_path / "fmus")
    assert result.status == "ok" and "DCMotor" in result.rebuilt
    assert (tmp_path / "fmus" / "EMCController.fmu").is_file()
    again = run_scenario(sc, tmp_path / "out2", plots=False, fmu_dir=tmp_path / "fmus")
    assert again.rebuilt == []
