"""``emc-cosim run`` and ``emc-cosim list``."""

import json
import subprocess
import sys

from cosim.cli import main
from cosim.recorder import read_results

REQUIRED = ("rmse_tracking", "rmse_model_error", "max_abs_model_error", "rms_u_trk", "n_steps",
            "n_lost", "wall_time_s")


def test_run_writes_results_metrics_and_plots(tmp_path, fmus_dir, capsys):
    out = tmp_path / "run"
    rc = main(["run", "motor_emc", "--out", str(out), "--fmu-dir", str(fmus_dir), "--set", "duration=3"])
    assert rc == 0
    metrics = json.loads((out / "metrics.json").read_text())
    for key in REQUIRED:
        assert key in metrics, key
    res = read_results(out / "results.csv")
    assert metrics["n_steps"] == len(res["time"]) > 100
    assert 0 < metrics["rmse_tracking"] < 1 and metrics["status"] == "ok"
    for png in ("speeds.png", "model_error.png", "intervals.png", "commands.png"):
        assert (out / png).stat().st_size > 10_000, png
    text = capsys.readouterr().out
    assert "RMSE tracking" in text and str(out) in text
    assert json.loads((out / "scenario.json").read_text())["duration"] == 3


def test_no_plots(tmp_path, fmus_dir):
    out = tmp_path / "run"
    assert main(["run", "motor_pi", "--out", str(out), "--fmu-dir", str(fmus_dir), "--set",
                 "duration=1", "--no-plots"]) == 0
    assert not list(out.glob("*.png"))
    assert json.loads((out / "metrics.json").read_text())["rmse_model_error"] is None   # PI has no e_m


def test_list_names_every_bundled_scenario(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert {line.split()[0] for line in lines} >= {"motor_emc", "motor_pi", "robot_emc"}
    assert all(len(line.split(maxsplit=1)) == 2 for line in lines)


def test_a_bad_scenario_exits_2_and_names_the_key(tmp_path, capsys):
    assert main(["run", "motor_emc", "--out", str(tmp_path), "--set", "timing.min=-0.01"]) == 2
    assert "timing.min: expected a number > 0" in capsys.readouterr().err


def test_a_failing_run_exits_1_and_says_where_it_stopped(tmp_path, fmus_dir, faulty_fmu, capsys):
    from cosim.scenario import load
    text = (load("motor_emc").file.read_text().replace('fmu = "DCMotor"', f'fmu = "{faulty_fmu}"')
            .replace('substep_flag = "sample"\n', "").replace("noise_std = 0.0", "fail_at = 1.0\nmode = 1")
            .replace('"motor.omega", "motor.current"', ""))
    (tmp_path / "f.toml").write_text(text)
    out = tmp_path / "out"
    assert main(["run", str(tmp_path / "f.toml"), "--out", str(out), "--fmu-dir", str(fmus_dir)]) == 1
    err = capsys.readouterr().err
    assert "run failed at t = 0.9" in err and "results up to there" in err
    assert json.loads((out / "metrics.json").read_text())["status"] == "failed"
    assert (out / "speeds.png").exists()                 # plots of what was run


def test_python_m_cosim(tmp_path, fmus_dir):
    run = subprocess.run([sys.executable, "-m", "cosim", "run", "robot_emc", "--out", str(tmp_path),
                          "--fmu-dir", str(fmus_dir), "--set", "duration=1", "--no-plots"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "robot_emc" in run.stdout
