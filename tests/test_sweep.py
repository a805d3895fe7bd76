"""Sweeps on Dask: the same runs as one by one, failures as rows, resume, a real cluster."""

from __future__ import annotations

import csv
import json
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from cosim.cli import main
from cosim.sweep import METRIC_KEYS, Sweep, SweepError, parse_grid, plan

GRID = ["timing.max=0.03,0.15", "instances.ctrl.parameters.exact_discretization=true,false"]


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def sweep(tmp_path, grids=GRID, seeds=2, sub="sw", **kwargs):
    s = Sweep("motor_emc", [parse_grid(g) for g in grids], seeds=seeds, out_dir=tmp_path / sub,
              overrides=["duration=3"], progress=False, **kwargs)
    return s, s.run()


def test_plan_is_the_cartesian_product_times_seeds():
    points = plan([parse_grid("a=1,2,3"), parse_grid('b="x","y"')], [5, 6])
    assert len(points) == 12 and len({p.run_id for p in points}) == 12
    assert points[0].overrides == ["a=1", 'b="x"', "seed=5"]
    with pytest.raises(SweepError, match="key given twice"):
        plan([parse_grid("a=1"), parse_grid("a=2")], [1])
    with pytest.raises(SweepError, match="expected key=v1,v2"):
        parse_grid("timing.max")
    with pytest.raises(SweepError, match="use --seeds"):
        plan([parse_grid("seed=1,2")], [1])


def test_a_bad_grid_key_stops_before_any_run(tmp_path):
    from cosim.scenario import ScenarioError
    with pytest.raises(ScenarioError, match="timing.mx: unknown key"):
        Sweep("motor_emc", [parse_grid("timing.mx=1,2")], out_dir=tmp_path, progress=False)


def test_sweep_equals_the_same_runs_one_by_one(tmp_path, fmus_dir):
    s, result = sweep(tmp_path, workers=2, fmu_dir=fmus_dir)
    assert (result.n_total, result.n_done, result.n_failed) == (8, 8, 0)
    got = rows(tmp_path / "sw" / "sweep.csv")
    assert len(got) == 8
    for row in got[:8:3]:                                  # a few, through the command line
        out = tmp_path / f"single_{row['seed']}_{row['timing.max']}_{row['instances.ctrl.parameters.exact_discretization']}"
        exact = row["instances.ctrl.parameters.exact_discretization"].lower()
        assert main(["run", "motor_emc", "--out", str(out), "--no-plots", "--fmu-dir", str(fmus_dir),
                     "--set", "duration=3", "--set", f"seed={row['seed']}",
                     "--set", f"timing.max={row['timing.max']}",
                     "--set", f"instances.ctrl.parameters.exact_discretization={exact}"]) in (0, 1)
        single = json.loads((out / "metrics.json").read_text())
        for key in METRIC_KEYS:
            if key == "wall_time_s":
                continue
            want = single[key]
            assert (float(row[key]) if row[key] != "" else None) == want, key


def test_each_worker_loads_each_fmu_once(tmp_path, fmus_dir):
    _, result = sweep(tmp_path, seeds=3, workers=2, fmu_dir=fmus_dir)
    got = rows(tmp_path / "sw" / "sweep.csv")
    per_worker = {}
    for r in got:
        per_worker.setdefault(r["worker"], []).append(int(r["fmu_loads"]))
    assert sum(len(v) for v in per_worker.values()) == 12
    assert any(len(v) > 2 for v in per_worker.values())          # workers did several runs
    assert all(max(v) == 2 for v in per_worker.values())         # EMCController + DCMotor, once


def test_failures_are_rows_and_the_others_complete(tmp_path, fmus_dir):
    grids = ["instances.ctrl.parameters.tau_m=0.036,-1.0", "timing.min=0.01,-0.01"]
    _, result = sweep(tmp_path, grids, seeds=1, workers=2, fmu_dir=fmus_dir, plot=None)
    got = {(r["instances.ctrl.parameters.tau_m"], r["timing.min"]): r for r in rows(tmp_path / "sw/sweep.csv")}
    assert len(got) == 4 and result.n_failed == 3
    assert got[("0.036", "0.01")]["status"] == "ok"
    bad_param = got[("-1.0", "0.01")]
    assert bad_param["status"] == "failed" and "tau_m = -1.0" in bad_param["error"]
    assert "timing.min: expected a number > 0" in got[("0.036", "-0.01")]["error"]
    summary = rows(tmp_path / "sw/summary.csv")
    assert [int(r["n_failed"]) for r in summary].count(1) == 3


def test_resume_does_not_redo_finished_runs(tmp_path, fmus_dir):
    _, first = sweep(tmp_path, seeds=1, workers=1, fmu_dir=fmus_dir)
    before = rows(tmp_path / "sw/sweep.csv")
    assert first.n_done == 4
    with pytest.raises(SweepError, match="use --resume"):
        sweep(tmp_path, seeds=2, workers=1, fmu_dir=fmus_dir)
    _, second = sweep(tmp_path, seeds=2, workers=1, fmu_dir=fmus_dir, resume=True)
    after = rows(tmp_path / "sw/sweep.csv")
    assert (second.n_skipped, second.n_done) == (4, 4)
    assert after[:4] == before
    assert sorted(int(r["seed"]) for r in after) == [1] * 4 + [2] * 4
    _, third = sweep(tmp_path, seeds=2, workers=1, fmu_dir=fmus_dir, resume=True)
    assert (third.n_skipped, third.n_done) == (8, 0)
    with pytest.raises(SweepError, match="different sweep"):
        sweep(tmp_path, grids=["timing.max=0.03"], seeds=1, workers=1, fmu_dir=fmus_dir, resume=True)


def test_summary_statistics_are_those_of_the_rows(tmp_path, fmus_dir):
    sweep(tmp_path, grids=["timing.max=0.03,0.05"], seeds=4, workers=2, fmu_dir=fmus_dir)
    got = rows(tmp_path / "sw/sweep.csv")
    for s in rows(tmp_path / "sw/summary.csv"):
        vals = np.array([float(r["rmse_tracking"]) for r in got if r["timing.max"] == s["timing.max"]])
        assert len(vals) == 4 == int(s["n_ok"])
        assert float(s["rmse_tracking_mean"]) == pytest.approx(vals.mean(), rel=1e-12)
        assert float(s["rmse_tracking_std"]) == pytest.approx(vals.std(ddof=1), rel=1e-9)
        assert float(s["rmse_tracking_max"]) == vals.max()
    assert (tmp_path / "sw" / "sweep_rmse_tracking.png").stat().st_size > 5000


def test_the_plot_axis_must_be_a_grid_key(tmp_path):
    with pytest.raises(SweepError, match="--plot-axis 'seed': expected one of the grid keys"):
        Sweep("motor_emc", [parse_grid("timing.max=0.03,0.05")], out_dir=tmp_path, plot_axis="seed",
              progress=False)


def test_plot_against_another_axis(tmp_path, fmus_dir):
    sweep(tmp_path, grids=["timing.max=0.03,0.05", "instances.ctrl.parameters.tau_m=0.036,0.1"], seeds=1,
          workers=2, fmu_dir=fmus_dir, plot="rms_u_trk", plot_axis="instances.ctrl.parameters.tau_m")
    assert (tmp_path / "sw" / "sweep_rms_u_trk.png").stat().st_size > 5000


def test_ctrl_c_keeps_the_finished_runs(tmp_path, fmus_dir, monkeypatch):
    import distributed

    real = distributed.as_completed

    def interrupted_after_one(futures):
        for i, fut in enumerate(real(futures)):
            if i == 1:
                raise KeyboardInterrupt
            yield fut

    monkeypatch.setattr(distributed, "as_completed", interrupted_after_one)
    _, result = sweep(tmp_path, seeds=2, workers=1, fmu_dir=fmus_dir, batch=3)
    assert result.interrupted and result.n_done == 3          # the first task's batch
    assert len(rows(tmp_path / "sw/sweep.csv")) == 3
    monkeypatch.setattr(distributed, "as_completed", real)
    _, resumed = sweep(tmp_path, seeds=2, workers=1, fmu_dir=fmus_dir, resume=True)
    assert (resumed.n_skipped, resumed.n_done) == (3, 5)


def test_short_runs_are_batched_into_few_tasks(tmp_path, fmus_dir):
    """About four tasks per worker (at most 16 runs each): the scheduler's cost per task is
    paid per batch, not per run; every run still gets its own row."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as cluster, Client(cluster) as client:
        tasks = []
        submit = client.submit

        def counted(fn, specs, *args, **kwargs):
            tasks.append(len(specs))
            return submit(fn, specs, *args, **kwargs)

        client.submit = counted
        _, result = sweep(tmp_path, seeds=4, client=client, fmu_dir=fmus_dir)      # 16 runs
        assert tasks == [4, 4, 4, 4] and result.n_done == 16 and result.n_failed == 0
        assert len(rows(tmp_path / "sw/sweep.csv")) == 16
        tasks.clear()
        _, result = sweep(tmp_path, sub="one", seeds=1, client=client, fmu_dir=fmus_dir, batch=1)
        assert tasks == [1, 1, 1, 1] and result.n_done == 4
    with pytest.raises(SweepError, match="batch = 0"):
        sweep(tmp_path, sub="bad", batch=0)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_real_scheduler_and_worker_on_localhost(tmp_path, fmus_dir):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    (tmp_path / "sched").mkdir()
    (tmp_path / "worker").mkdir()
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                                  "127.0.0.1", "--port", str(port), "--no-dashboard"],
                                 cwd=tmp_path / "sched", stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = None
    try:
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                   "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
                                   "--local-directory", str(tmp_path / "worker")],
                                  cwd=tmp_path / "worker", stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        from distributed import Client
        deadline = time.time() + 60
        while True:                                       # wait for the worker to register
            try:
                with Client(address, timeout="5s") as c:
                    if c.scheduler_info()["workers"]:
                        break
            except OSError:
                pass
            assert time.time() < deadline, "the dask worker did not come up"
            time.sleep(0.5)
        rc = main(["sweep", "motor_emc", "--grid", "timing.max=0.03,0.05", "--seeds", "2",
                   "--scheduler", address, "--out", str(tmp_path / "out"), "--set", "duration=2",
                   "--fmu-dir", str(fmus_dir)])
        assert rc == 0
        got = rows(tmp_path / "out/sweep.csv")
        assert len(got) == 4 and all(r["status"] == "ok" for r in got)
        assert len({r["worker"] for r in got}) == 1
    finally:
        for p in (worker, scheduler):
            if p is not None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
