"""Benchmark (not a test): sweeps on Dask against the same runs in one process.

Three questions, each measured with the runs interleaved and repeated (the VM is noisy):

1. **A run in a worker against the same run in one process.** The per-step cost of motor_emc
   (``loop_wall_s / n_steps`` from its metrics) in a clean process (a child with nothing but the
   run) and in a Dask worker (a LocalCluster of one worker, with the workers' statistical
   profiler on, dask's default, and off, ours).
2. **2 workers against 1** on ``--runs`` runs of ``--duration`` s simulated, FMUs already loaded
   on every worker (a warm-up sweep), cluster start-up measured apart; batched (ours: about four
   tasks per worker) and one task per run (``batch=1``, as before).
3. The plain loop of the same runs in one process, for the per-run cost of the sweep itself.

    python bench/sweep_speedup.py [--runs 32] [--duration 5] [--kind python] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GRID = "instances.ctrl.parameters.exact_discretization=false,true"
CHILD = """
import json, sys, tempfile, time
from cosim.master import Master
from cosim.scenario import load
out, start = [], time.perf_counter()
for seed in range(1, int(sys.argv[3]) + 1):
    sc = load("motor_emc", [f"duration={sys.argv[1]}", f"seed={seed}", f"master.fmu_kind={sys.argv[2]}"])
    m = Master(sc, tempfile.mkdtemp(), plots=False, record=False)
    m.run()
    out.append(m.loop_wall_s / m.n_steps)
print(json.dumps({"per_step": out, "total_s": time.perf_counter() - start}))
"""


def one_run(duration: float, kind: str, seed: int) -> float:
    """Seconds per step of one run (called in a worker)."""
    from cosim.master import Master
    from cosim.paths import default_fmu_dir
    from cosim.scenario import load
    from cosim.worker import _cached_fmu

    sc = load("motor_emc", [f"duration={duration}", f"seed={seed}", f"master.fmu_kind={kind}"])
    m = Master(sc, tempfile.mkdtemp(), plots=False, record=False, fmu_loader=_cached_fmu,
               build=False, fmu_dir=default_fmu_dir(kind))
    m.run()
    return m.loop_wall_s / m.n_steps


def worker_vs_process(args) -> dict:
    import dask
    from distributed import Client, LocalCluster

    out = {}
    for profile in (True, False):
        with dask.config.set({"distributed.worker.profile.enabled": profile}):
            cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=40)
        with cluster, Client(cluster) as client:
            client.submit(one_run, args.duration, args.kind, 1, pure=False).result()
            local, remote = [], []
            for _ in range(args.repeat * 2):
                run = subprocess.run([sys.executable, "-c", CHILD, str(4 * args.duration), args.kind, "4"],
                                     capture_output=True, text=True, check=True)
                local += json.loads(run.stdout.strip().splitlines()[-1])["per_step"]
                remote += [client.submit(one_run, 4 * args.duration, args.kind, s, pure=False).result()
                           for s in range(1, 5)]
        out[profile] = (statistics.median(local), statistics.median(remote))
    return out


def sweeps(args, work: Path) -> dict:
    import dask
    from distributed import Client, LocalCluster

    from cosim.sweep import Sweep, parse_grid

    grid, over = [parse_grid(GRID)], [f"duration={args.duration}", f"master.fmu_kind={args.kind}"]
    times: dict = {}
    for rep in range(args.repeat):
        for workers in (1, 2):
            start = time.perf_counter()
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
            with cluster, Client(cluster) as client:
                times.setdefault(("startup", workers), []).append(time.perf_counter() - start)
                Sweep("motor_emc", grid, seeds=workers * 2, out_dir=work / f"warm{rep}{workers}",
                      client=client, overrides=over, progress=False, plot=None).run()
                for batch in (None, 1):
                    r = Sweep("motor_emc", grid, seeds=args.runs // 2, client=client, overrides=over,
                              out_dir=work / f"s{rep}{workers}{batch}", progress=False, plot=None,
                              batch=batch).run()
                    assert r.n_done == args.runs and r.n_failed == 0
                    times.setdefault((batch, workers), []).append(r.wall_time_s)
    return {k: statistics.median(v) for k, v in times.items()}


def plain(args) -> float:
    """Seconds for the same runs one after the other in one process (its imports aside)."""
    run = subprocess.run([sys.executable, "-c", CHILD, str(args.duration), args.kind, str(args.runs)],
                         capture_output=True, text=True, check=True)
    return json.loads(run.stdout.strip().splitlines()[-1])["total_s"]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=32)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--kind", default="python", choices=("python", "native"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    from cosim.paths import default_fmu_dir, ensure_built

    ensure_built(default_fmu_dir(args.kind), kind=args.kind)
    wp = worker_vs_process(args)
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        t = sweeps(args, Path(tmp))
    p = plain(args)
    us = lambda x: f"{x * 1e6:.1f}"   # noqa: E731
    lines = [
        f"## Sweeps, {args.kind} FMUs ({time.strftime('%Y-%m-%d')})", "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()};"
        f" motor_emc. Reproduce: `python bench/sweep_speedup.py --runs {args.runs} --duration"
        f" {args.duration:g} --kind {args.kind} --repeat {args.repeat}`. Medians.", "",
        f"A run in a worker against the same run in a clean process ({4 * args.duration:g} s simulated,"
        " µs per step of the loop, interleaved):", "",
        "| workers' profiler | clean process | Dask worker | worker / process |", "|---|---|---|---|",
    ] + [f"| {'on (dask default)' if prof else 'off (ours)'} | {us(a)} | {us(b)} | {b / a:.3f} |"
         for prof, (a, b) in wp.items()] + [
        "", f"{args.runs} runs of {args.duration:g} s simulated (FMUs loaded on every worker"
        " beforehand; wall time of the sweep, cluster start-up apart):", "",
        "| tasks | 1 worker (s) | 2 workers (s) | speed-up |", "|---|---|---|---|",
    ] + [f"| {label} | {t[(b, 1)]:.3f} | {t[(b, 2)]:.3f} | {t[(b, 1)] / t[(b, 2)]:.2f}× |"
         for b, label in ((None, "batched (default)"), (1, "one per run"))] + [
        "", f"Cluster start-up: {t[('startup', 1)]:.2f} s (1 worker), {t[('startup', 2)]:.2f} s (2)."
        f" The same {args.runs} runs in a plain loop in one process: {p:.3f} s"
        f" ({(t[(None, 1)] - p) / args.runs * 1e3:+.1f} ms per run for the 1-worker sweep).",
        f"Goals: worker ≤ 1.1× process: {'PASS' if wp[False][1] / wp[False][0] <= 1.1 else 'FAIL'};"
        f" 2 workers ≥ 1.8× one: {'PASS' if t[(None, 1)] / t[(None, 2)] >= 1.8 else 'FAIL'}.", "",
    ]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        path = Path(__file__).parent / "sweep_results.md"
        head = "# Sweep benchmarks\n\nWritten by `bench/sweep_speedup.py`; the newest run last.\n\n"
        path.write_text((path.read_text() if path.exists() and path.read_text().startswith("# Sweep benchmarks\n\nWritten")
                         else head) + "\n" + text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
