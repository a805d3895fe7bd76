"""Benchmark (not a test): a 40-run sweep on 1 and 2 local workers, and the same 40 runs in a
plain loop in one process. Prints a table and writes bench/sweep_results.md.

    python bench/sweep_speedup.py [--runs 40] [--duration 20]
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

from cosim.master import run_scenario
from cosim.paths import default_fmu_dir, ensure_built
from cosim.scenario import load
from cosim.sweep import Sweep, parse_grid


def cluster_startup(workers: int) -> float:
    from distributed import Client, LocalCluster

    t = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=40) as cluster, Client(cluster):
        up = time.perf_counter() - t
    return up


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args()
    fmu_dir = default_fmu_dir()
    ensure_built(fmu_dir)
    overrides = [f"duration={args.duration}"]
    seeds = args.runs // 2
    grid = [parse_grid("instances.ctrl.parameters.exact_discretization=false,true")]
    work = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        t = time.perf_counter()
        n = 0
        for exact in ("false", "true"):
            for i in range(seeds):
                sc = load("motor_emc", overrides + [f"seed={1 + i}",
                                                    f"instances.ctrl.parameters.exact_discretization={exact}"])
                r = run_scenario(sc, work / f"plain_{n}", plots=False, fmu_dir=fmu_dir)
                assert r.status == "ok", r.error
                n += 1
        plain = time.perf_counter() - t
        times = {}
        for workers in (1, 2):
            s = Sweep("motor_emc", grid, seeds=seeds, out_dir=work / f"sweep_{workers}", workers=workers,
                      overrides=overrides, progress=False, plot=None, fmu_dir=fmu_dir)
            res = s.run()
            assert res.n_failed == 0 and res.n_done == n
            times[workers] = res.wall_time_s
        up = {w: cluster_startup(w) for w in (1, 2)}
    finally:
        shutil.rmtree(work, ignore_errors=True)
    speedup = times[1] / times[2]
    speedup_compute = (times[1] - up[1]) / (times[2] - up[2])
    overhead = (times[1] - up[1] - plain) / n
    lines = [
        f"# Sweep benchmark ({n} runs of motor_emc, {args.duration:g} s simulated each)",
        "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}."
        f" Reproduce: `python bench/sweep_speedup.py --runs {args.runs} --duration {args.duration:g}`.",
        "",
        "| how | wall time (s) | per run (s) |",
        "|---|---|---|",
        f"| plain loop, one process | {plain:.2f} | {plain / n:.3f} |",
        f"| sweep, 1 worker | {times[1]:.2f} | {times[1] / n:.3f} |",
        f"| sweep, 2 workers | {times[2]:.2f} | {times[2] / n:.3f} |",
        f"| local cluster start-up alone, 1 / 2 workers | {up[1]:.2f} / {up[2]:.2f} | |",
        "",
        f"Speed-up 2 workers vs 1: **{speedup:.2f}x** including cluster start-up,"
        f" {speedup_compute:.2f}x without it (goal >= 1.7x).",
        f"Per-run overhead of the sweep against the plain loop (1 worker, start-up excluded):"
        f" {overhead * 1e3:+.1f} ms per run.",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    (Path(__file__).parent / "sweep_results.md").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
