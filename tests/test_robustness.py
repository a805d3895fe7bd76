"""Faults, bad input and extreme timing: a clear error naming FMU, call, time and status;
results up to the failure on disk; never a crash, a hang or a silent NaN."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import time
import zipfile

import numpy as np
import pytest

from cosim.cli import main
from cosim.fmu import FMUFile, FMULoadError
from cosim.master import run_scenario
from cosim.recorder import read_results
from cosim.scenario import ScenarioError, load


def plant_scenario(tmp_path, fmu, params: dict, extra: str = "", name="s.toml"):
    """motor_emc with its plant replaced by another FMU (same variable names V, omega_meas)."""
    text = load("motor_emc").file.read_text()
    text = text.replace('fmu = "DCMotor"', f'fmu = "{fmu}"').replace('substep_flag = "sample"\n', "")
    text = text.replace("noise_std = 0.0", "\n".join(f"{k} = {v}" for k, v in params.items()))
    text = text.replace('"motor.omega", "motor.current"', "")
    path = tmp_path / name
    path.write_text(text + extra)
    return path


def run(path, out, overrides=(), **kw):
    return run_scenario(load(path, list(overrides)), out, plots=False, **kw)


# ------------------------------------------------------------------ faults of an FMU
def test_fmi2error_at_t_stops_the_run_naming_fmu_call_time_status(tmp_path, fmus_dir, error_plant):
    path = plant_scenario(tmp_path, error_plant, {"fail_at": 2.0, "mode": 1})
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--fmu-dir", str(fmus_dir), "--no-plots"]) == 1
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "failed"
    for word in ("FMU 'motor'", "fmi2DoStep", "fmi2Error", "injected fmi2Error"):
        assert word in m["error"], word
    assert m["stopped_at_s"] == pytest.approx(2.0, abs=0.031)
    res = read_results(out / "results.csv")
    assert res["time"][-1] < 2.0 and len(res["time"]) == m["n_steps"] > 60


def test_discard_of_long_steps_is_retried_with_shorter_steps(tmp_path, fmus_dir, error_plant):
    path = plant_scenario(tmp_path, error_plant, {"mode": 3, "max_step": 0.015})
    result = run(path, tmp_path / "out", ["duration=3"], fmu_dir=fmus_dir)
    assert result.status == "ok", result.error
    res = read_results(tmp_path / "out/results.csv")
    assert result.metrics["n_discard_retries"] == int(np.sum(res["interval"] > 0.015)) > 10
    assert abs(res["motor.omega_meas"][-1] - 6.0) < 0.5             # the loop still works


def test_discard_that_retrying_cannot_cure_is_a_clear_stop(tmp_path, fmus_dir, error_plant):
    path = plant_scenario(tmp_path, error_plant, {"mode": 2, "fail_at": 1.0})
    result = run(path, tmp_path / "out", fmu_dir=fmus_dir)
    assert result.status == "failed"
    assert "fmi2Discard" in result.error and "retries with halved steps" in result.error
    assert result.metrics["stopped_at_s"] == pytest.approx(1.0, abs=1e-6)
    assert read_results(tmp_path / "out/results.csv")["time"][-1] < 1.0


@pytest.mark.parametrize("mode, words", [
    (1, ("fmi2Discard", "injected failure")),          # pythonfmu: Discard with an error log
    (2, ("fmi2Fatal", "injected exception")),          # pythonfmu: a Python exception
    (3, ("non-finite", "motor.omega_meas = nan")),     # NaN output
])
def test_faulty_python_fmus_stop_cleanly(tmp_path, fmus_dir, faulty_fmu, mode, words):
    path = plant_scenario(tmp_path, faulty_fmu, {"fail_at": 1.5, "mode": mode})
    result = run(path, tmp_path / "out", fmu_dir=fmus_dir)
    assert result.status == "failed"
    for word in words:
        assert word in result.error, (word, result.error)
    assert result.metrics["stopped_at_s"] == pytest.approx(1.5, abs=0.031)
    res = read_results(tmp_path / "out/results.csv")
    assert np.all(np.isfinite(res["motor.omega_meas"]))             # no NaN reached the results
    assert res["time"][-1] < 1.5


def test_nan_from_a_c_fmu(tmp_path, fmus_dir, error_plant):
    path = plant_scenario(tmp_path, error_plant, {"fail_at": 0.5, "mode": 4})
    result = run(path, tmp_path / "out", fmu_dir=fmus_dir)
    assert result.status == "failed" and "motor.omega_meas = nan" in result.error


def test_a_slow_fmu_meets_the_wall_clock_limit(tmp_path, fmus_dir, faulty_fmu):
    path = plant_scenario(tmp_path, faulty_fmu, {"fail_at": 1.0, "mode": 4, "delay": 0.05})
    start = time.perf_counter()
    result = run(path, tmp_path / "out", fmu_dir=fmus_dir, max_wall_time=1.5)
    assert time.perf_counter() - start < 10
    assert result.status == "timeout" and "wall-clock limit of 1.5 s" in result.error
    res = read_results(tmp_path / "out/results.csv")
    assert 1.0 < res["time"][-1] < 10.0 and len(res["time"]) == result.metrics["n_steps"]


def test_a_hung_fmu_call_ends_the_process_with_results_kept(tmp_path, fmus_dir, faulty_fmu):
    path = plant_scenario(tmp_path, faulty_fmu, {"fail_at": 1.0, "mode": 4, "delay": 60.0})
    out = tmp_path / "out"
    start = time.perf_counter()
    run_ = subprocess.run([sys.executable, "-m", "cosim", "run", str(path), "--out", str(out),
                           "--fmu-dir", str(fmus_dir), "--no-plots", "--max-wall-time", "1"],
                          capture_output=True, text=True, timeout=60)
    assert time.perf_counter() - start < 30
    assert run_.returncode == 124, run_.stderr
    assert "did not return" in run_.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "timeout" and m["stopped_at_s"] == pytest.approx(1.0, abs=0.031)
    assert read_results(out / "results.csv")["time"][-1] < 1.0


# ------------------------------------------------------------------ bad input: nothing written
def assert_nothing_written(out):
    assert not out.exists() or not any(out.iterdir()), list(out.iterdir())


@pytest.mark.parametrize("variant, message", [
    ("not_zip", "not an FMU (not a zip archive)"),
    ("missing", "no such FMU file"),
    ("model_exchange", "no CoSimulation interface"),
    ("no_binary", "no binary for this platform"),
    ("wrong_guid", "fmi2Instantiate"),
])
def test_unusable_fmu_files(tmp_path, fmus_dir, variant, message):
    from tests.fmus.c.build import build_error_plant

    d = tmp_path / "fmu"
    d.mkdir()
    if variant == "not_zip":
        fmu = d / "Junk.fmu"
        fmu.write_bytes(b"this is not a zip archive")
    elif variant == "missing":
        fmu = d / "Nowhere.fmu"
    else:
        fmu = build_error_plant(d, model_exchange_only=variant == "model_exchange",
                                drop_binary=variant == "no_binary",
                                md_guid="{00000000-0000-0000-0000-000000000000}" if variant == "wrong_guid" else None)
    path = plant_scenario(tmp_path, fmu, {"mode": 0})
    out = tmp_path / "out"
    with pytest.raises(ScenarioError, match=re.escape(message)):
        run(path, out, fmu_dir=fmus_dir)
    assert_nothing_written(out)
    assert main(["run", str(path), "--out", str(out), "--fmu-dir", str(fmus_dir)]) == 2
    assert_nothing_written(out)


@pytest.mark.parametrize("overrides, key, message", [
    (["colour=1"], "colour", "unknown key"),
    (["duration=-3"], "duration", "expected a number > 0"),
    (['seed="one"'], "seed", "expected an integer"),
    (["instances.ctrl.parameters.tau_m=-1.0"], "instances", "tau_m = -1.0"),
    (["instances.motor.parameters.counts_per_rev=0"], "instances", "counts_per_rev = 0"),
])
def test_bad_scenarios_write_nothing(tmp_path, fmus_dir, overrides, key, message):
    out = tmp_path / "out"
    with pytest.raises(ScenarioError) as err:
        run("motor_emc", out, overrides, fmu_dir=fmus_dir)
    assert err.value.key == key and message in str(err.value)
    assert_nothing_written(out)


@pytest.mark.parametrize("content, message", [
    ("", "expected at least two sample times, got 0"),
    ("t\n", "expected at least two sample times, got 0"),
    ("0.0\n0.02\n0.01\n0.05\n", "times must increase strictly; 0.01 follows 0.02"),
    ("0.0\n0.02\nnan\n", "not a finite time"),
    ("0.0\nabc\n", "row 2: expected a time"),
])
def test_bad_timestamp_files(tmp_path, fmus_dir, content, message):
    stamps = tmp_path / "stamps.csv"
    stamps.write_text(content)
    out = tmp_path / "out"
    with pytest.raises(ScenarioError, match=re.escape(message)) as err:
        run("motor_emc", out, ["timing.kind=replay", f'timing.file="{stamps}"'], fmu_dir=fmus_dir)
    assert err.value.key == "timing" and str(stamps) in str(err.value)
    assert_nothing_written(out)


# ------------------------------------------------------------------ extreme timing
def finite_and_bounded(res, supply=12.0):
    for col, values in res.items():
        assert np.all(np.isfinite(values)), col
    assert np.max(np.abs(res["ctrl.u"])) <= supply


@pytest.mark.parametrize("exact", ["false", "true"])
def test_microsecond_intervals(tmp_path, fmus_dir, exact):
    result = run("motor_emc", tmp_path / "out", ["timing.kind=fixed", "timing.step=1e-6", "duration=0.01",
                                                  f"instances.ctrl.parameters.exact_discretization={exact}"],
                 fmu_dir=fmus_dir)
    assert result.status == "ok", result.error
    res = read_results(tmp_path / "out/results.csv")
    assert len(res["time"]) == 10000
    finite_and_bounded(res)


def test_ten_second_intervals_exact(tmp_path, fmus_dir):
    result = run("motor_emc", tmp_path / "out", ["timing.kind=fixed", "timing.step=10", "duration=300",
                                                  "instances.ctrl.parameters.exact_discretization=true"],
                 fmu_dir=fmus_dir)
    assert result.status == "ok", result.error
    res = read_results(tmp_path / "out/results.csv")
    finite_and_bounded(res)
    assert abs(res["motor.omega"][-1] - (-4.0)) < 0.5       # it still controls


def test_ten_second_intervals_euler_never_gives_nan(tmp_path, fmus_dir):
    """Forward Euler's model is far off at 10 s (A_c = 1 - 10/0.036): whatever it does, the
    results stay finite and the command within the supply; if the internal model diverged the
    run would stop with a clear error (tests/test_emc.py), never with NaN."""
    result = run("motor_emc", tmp_path / "out", ["timing.kind=fixed", "timing.step=10", "duration=3000"],
                 fmu_dir=fmus_dir)
    res = read_results(tmp_path / "out/results.csv")
    finite_and_bounded(res)
    assert result.status == "ok" or "internal model diverged" in result.error
    assert len(res["time"]) == (300 if result.status == "ok" else result.metrics["n_steps"])


def test_a_90_percent_loss_burst(tmp_path, fmus_dir):
    result = run("motor_emc", tmp_path / "out", [
        "network.sensor.loss.kind=gilbert_elliott", "network.sensor.loss.p_gb=0.02",
        "network.sensor.loss.p_bg=0.02", "network.sensor.loss.loss_bad=0.9", "duration=20"],
        fmu_dir=fmus_dir)
    assert result.status == "ok"
    res = read_results(tmp_path / "out/results.csv")
    finite_and_bounded(res)
    lost = res["ctrl.y.lost"]
    burst = max(len(run_) for run_ in "".join("x" if x else "." for x in lost > 0.5).split("."))
    assert burst >= 20                                          # long bursts happened
    assert np.sqrt(np.mean((res["ctrl.y_bar"] - res["motor.omega"]) ** 2)) < 0.5


@pytest.mark.parametrize("link", ["sensor", "actuator"])
def test_a_two_second_outage_and_the_recovery(tmp_path, fmus_dir, link):
    result = run("critical_timing", tmp_path / "out", [f"network.{link}.loss.outages=[[2.0, 4.0]]",
                                                       "timing.max=0.03", "duration=7"], fmu_dir=fmus_dir)
    assert result.status == "ok"
    res = read_results(tmp_path / "out/results.csv")
    finite_and_bounded(res)
    t = res["time"]
    col = "ctrl.y.lost" if link == "sensor" else "motor.V.lost"
    assert np.all(res[col][(t >= 2.0) & (t < 4.0)] == 1) and np.all(res[col][t >= 4.0] == 0)
    err = np.abs(res["ctrl.y_bar"] - res["motor.omega"])
    assert np.max(err[(t > 5.0) & (t < 7.0)]) < 0.3               # recovered within a second


# ------------------------------------------------------------------ the .fmu is a zip with code
def test_zip_entries_that_climb_out_are_refused(tmp_path, fmus_dir):
    evil = tmp_path / "Evil.fmu"
    shutil.copy(fmus_dir / "DCMotor.fmu", evil)
    with zipfile.ZipFile(evil, "a") as z:
        z.writestr("resources/../../escaped.txt", "gotcha")
    with pytest.raises(FMULoadError, match="would be extracted outside its folder"):
        FMUFile(evil)
    assert not list(tmp_path.rglob("escaped.txt"))
    assert not list((tmp_path.parent).glob("escaped.txt"))


def test_temporary_folders_are_removed_after_a_run(tmp_path, fmus_dir, monkeypatch):
    import cosim.fmu as fmu_module

    made = []
    real = fmu_module.tempfile.mkdtemp

    def tracking(*a, **k):
        made.append(real(*a, **k))
        return made[-1]

    monkeypatch.setattr(fmu_module.tempfile, "mkdtemp", tracking)
    run("motor_emc", tmp_path / "ok", ["duration=0.5"], fmu_dir=fmus_dir)
    with pytest.raises(ScenarioError):
        run("motor_emc", tmp_path / "bad", ["duration=0.5", "instances.ctrl.parameters.tau_m=-1.0"],
            fmu_dir=fmus_dir)
    assert len(made) == 4 and not any(__import__("os").path.exists(d) for d in made)
