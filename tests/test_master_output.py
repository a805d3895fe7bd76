"""What a run records: every k-th point, chosen variables, results.npy beside or instead of
results.csv, no results at all (sweeps); and memory that does not grow with the run's length."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from cosim.master import Master, run_scenario
from cosim.recorder import read_results
from cosim.scenario import ScenarioError, load

BASE = ["duration=3", "master.fmu_kind=native", "output.plots=false"]


@pytest.fixture(scope="module")
def full(native_fmus_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("full")
    r = run_scenario(load("motor_emc", BASE), out, fmu_dir=native_fmus_dir)
    assert r.status == "ok"
    return read_results(out / "results.csv"), r.metrics


def run(native_fmus_dir, tmp_path, *overrides, **kwargs):
    r = run_scenario(load("motor_emc", BASE + list(overrides)), tmp_path, fmu_dir=native_fmus_dir, **kwargs)
    assert r.status == "ok", r.error
    return r


def same_metrics(a: dict, b: dict) -> bool:
    skip = {"wall_time_s", "loop_wall_s"}
    return {k: v for k, v in a.items() if k not in skip} == {k: v for k, v in b.items() if k not in skip}


def test_every_kth_point_is_recorded_and_the_metrics_use_them_all(native_fmus_dir, tmp_path, full):
    rows, metrics = full
    r = run(native_fmus_dir, tmp_path, "output.every=5")
    got = read_results(tmp_path / "results.csv")
    assert list(got) == list(rows)
    for c in rows:
        assert np.array_equal(got[c], rows[c][::5]), c
    assert same_metrics(r.metrics, metrics)
    with pytest.raises(ScenarioError, match="output.every: expected an integer >= 1"):
        load("motor_emc", ["output.every=0"])


def test_chosen_variables_only(native_fmus_dir, tmp_path, full):
    rows, metrics = full
    r = run(native_fmus_dir, tmp_path, 'output.variables=["ctrl.u", "motor.omega_meas"]')
    got = read_results(tmp_path / "results.csv")
    assert list(got) == ["time", "interval", "ctrl.u", "motor.omega_meas"]
    assert all(np.array_equal(got[c], rows[c]) for c in got)
    assert same_metrics(r.metrics, metrics)
    with pytest.raises(ScenarioError, match="output.variables: ctrl.k_v: not a column of this run"):
        run_scenario(load("motor_emc", BASE + ['output.variables=["ctrl.k_v"]']), tmp_path / "x",
                     fmu_dir=native_fmus_dir)


@pytest.mark.parametrize("fmt, files", [("npy", {"results.npy"}),
                                        ("csv+npy", {"results.csv", "results.npy"})])
def test_results_npy_holds_the_same_rows(native_fmus_dir, tmp_path, full, fmt, files):
    rows, _ = full
    run(native_fmus_dir, tmp_path, f'output.format="{fmt}"')
    assert {p.name for p in tmp_path.glob("results.*")} == files
    data = np.load(tmp_path / "results.npy")
    assert list(data.dtype.names) == list(rows)
    assert all(np.array_equal(data[c], rows[c]) for c in rows)


def test_a_run_without_recording_gives_the_same_metrics(native_fmus_dir, tmp_path, full):
    _, metrics = full
    sc = load("motor_emc", BASE)
    m = Master(sc, tmp_path, fmu_dir=native_fmus_dir, record=False)
    r = m.run()
    assert not list(tmp_path.glob("results.*")) and same_metrics(r.metrics, metrics)
    assert m.n_steps == metrics["n_steps"] and m.loop_wall_s > 0


MEMORY = textwrap.dedent('''
    import json, resource, sys, tempfile
    from cosim.master import run_scenario
    from cosim.scenario import load
    sc = load("motor_emc", ["master.fmu_kind=native", "timing.kind=fixed", "timing.step=0.001",
                            f"duration={sys.argv[2]}", "output.plots=false"])
    r = run_scenario(sc, tempfile.mkdtemp(), fmu_dir=sys.argv[1])
    print(json.dumps({"n": r.metrics["n_steps"],
                      "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
''')


def test_memory_does_not_grow_with_the_length_of_the_run(native_fmus_dir):
    """A run ten times as long needs no more memory: points, losses and rows go by in blocks."""
    out = []
    for duration in (20, 200):          # 20 000 and 200 000 steps
        p = subprocess.run([sys.executable, "-c", MEMORY, str(native_fmus_dir), str(duration)],
                           capture_output=True, text=True, timeout=600, check=True)
        out.append(json.loads(p.stdout.strip().splitlines()[-1]))
    assert [o["n"] for o in out] == [20000, 200000]
    assert out[1]["rss_mb"] - out[0]["rss_mb"] < 15, out


def test_the_points_are_drawn_a_block_at_a_time_as_the_run_goes(native_fmus_dir, tmp_path, monkeypatch):
    """What keeps a 10^7-step run in constant memory: block k + 1 of communication points is
    made only once the steps of block k are done."""
    import cosim.master as master_module

    real = master_module.timing_model
    seen = []

    class Watched:
        def __init__(self, model):
            self.model = model

        def chunks(self, duration, size):
            for block in self.model.chunks(duration, size):
                seen.append((len(block), m.steps_made))
                yield block

    monkeypatch.setattr(master_module, "timing_model", lambda spec, seed: Watched(real(spec, seed)))
    m = Master(load("motor_emc", BASE), tmp_path, fmu_dir=native_fmus_dir, chunk=20)
    r = m.run()
    assert r.status == "ok" and len(seen) > 3
    assert all(n <= 21 for n, _ in seen)
    assert [done for _, done in seen] == [20 * k for k in range(len(seen))]


def test_an_output_folder_that_cannot_be_written_is_a_clear_error(native_fmus_dir, tmp_path, capsys):
    from cosim.cli import main

    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["run", "motor_emc", "--fmu-kind", "native", "--fmu-dir", str(native_fmus_dir),
                 "--out", str(blocker / "run"), "--set", "duration=1", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "emc-cosim: error:" in err and "file/run: the output folder cannot be written" in err
