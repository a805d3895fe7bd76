"""Command line: ``emc-cosim`` (also ``python -m cosim``)."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from emc_fmu import DCMotor, EMCController, EMCParams, constants as c
from emc_fmu.build import BuildError
from emc_fmu.errors import ModelError

from .fmu import FMUError
from .observers import ResultsError
from .plain import closed_loop
from .reference import PAPER_PROFILE
from .scenario import FMU_KINDS, ScenarioError, bundled, load
from .sweep import SweepError
from .timing import TimingError, UniformTiming


def _demo(args: argparse.Namespace) -> int:
    """Closed loop of the plain models (no FMU): EMC on the DC motor, paper profile."""
    times = UniformTiming(args.tmin, args.tmax, seed=args.seed).points(args.duration)
    ctrl = EMCController(EMCParams(discretization=args.discretization))
    start = time.perf_counter()
    out = closed_loop(ctrl, DCMotor(), times, PAPER_PROFILE)
    wall = time.perf_counter() - start
    settle = min(2.0, 0.5 * args.duration)
    steady = out["t"] > settle
    rmse = float(np.sqrt(np.mean((out["y_bar"] - out["y"]) ** 2)))
    em_rms = float(np.sqrt(np.mean(out["e_m"][steady] ** 2)))
    print(f"EMC on the DC motor, plain models, {args.discretization} discretisation")
    print(f"  timing      Ts uniform in [{args.tmin * 1e3:.0f}, {args.tmax * 1e3:.0f}] ms, seed {args.seed}:"
          f" {len(out['t'])} steps in {args.duration:g} s (mean {np.mean(out['h']) * 1e3:.1f} ms)")
    print(f"  reference   +6 rad/s, then -4 rad/s at 5 s, first-order with mu_R = {c.MU_R} rad/s")
    print(f"  tracking    RMSE(y_bar - y) = {rmse:.4f} rad/s")
    print(f"  model error RMS(e_m) after {settle:g} s = {em_rms:.4f} rad/s  (encoder resolution at 10 ms: "
          f"{c.ENCODER_RESOLUTION_RAD_S:.4f})")
    print(f"  command     max |u| = {np.max(np.abs(out['u'])):.2f} V   wall time {wall:.3f} s")
    return 0


def _overrides(args: argparse.Namespace) -> list[str]:
    """--set values, and --fmu-kind as the scenario key master.fmu_kind."""
    kind = [f"master.fmu_kind={args.fmu_kind}"] if getattr(args, "fmu_kind", None) else []
    return list(args.set or []) + kind


def _fmt(x) -> str:
    return "-" if x is None else (f"{x:.4f}" if isinstance(x, float) else str(x))


def _run(args: argparse.Namespace) -> int:
    from .master import run_scenario

    scenario = load(args.scenario, _overrides(args))
    out = Path(args.out) if args.out else Path("runs") / scenario.name
    result = run_scenario(scenario, out, fmu_dir=args.fmu_dir, plots=False if args.no_plots else None,
                          max_wall_time=args.max_wall_time, hard_timeout=args.max_wall_time is not None,
                          progress=args.progress)
    m = result.metrics
    if result.rebuilt:
        print(f"built the FMUs ({', '.join(result.rebuilt)}): they were missing or stale")
    print(f"{scenario.name}: {scenario.description}")
    print(f"  {m.get('n_steps', 0)} steps, t = {_fmt(m.get('t_start'))} .. {_fmt(m.get('t_end'))} s,"
          f" intervals {_fmt(m.get('min_interval_s'))} .. {_fmt(m.get('max_interval_s'))} s,"
          f" {m.get('n_lost', 0)} packets lost")
    print(f"  RMSE tracking {_fmt(m.get('rmse_tracking'))} rad/s   RMSE e_m {_fmt(m.get('rmse_model_error'))}"
          f" (max {_fmt(m.get('max_abs_model_error'))}) rad/s   RMS u_trk {_fmt(m.get('rms_u_trk'))} V")
    print(f"  wall time {m['wall_time_s']:.2f} s   results in {out}/")
    if result.status != "ok":
        print(f"emc-cosim: run {result.status} at t = {_fmt(m.get('stopped_at_s'))} s: {result.error}\n"
              f"  the results up to there are in {out}/results.csv", file=sys.stderr)
        return 1
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from .sweep import Sweep, parse_grid

    grids = [parse_grid(g) for g in args.grid or []]
    scenario_name = Path(args.scenario).stem
    out = Path(args.out) if args.out else Path("sweeps") / scenario_name
    sweep = Sweep(args.scenario, grids, seeds=args.seeds, out_dir=out, workers=args.workers,
                  scheduler=args.scheduler, resume=args.resume, overrides=_overrides(args),
                  fmu_dir=args.fmu_dir, max_wall_time=args.max_wall_time,
                  keep_results=args.keep_results, plot=args.plot, plot_axis=args.plot_axis,
                  batch=args.batch)
    where = args.scheduler or f"a local cluster of {args.workers or os.cpu_count()} worker(s)"
    print(f"sweep of {scenario_name}: {len(sweep.points)} runs"
          f" ({' x '.join(str(len(v)) for _, v in grids) or '1'} grid points x {args.seeds} seeds) on {where}")
    result = sweep.run()
    print(f"  {result.n_done} runs done ({result.n_failed} failed), {result.n_skipped} already in"
          f" {out}/sweep.csv, {result.wall_time_s:.1f} s")
    print(f"  {out}/sweep.csv, {out}/summary.csv" + (f", {out}/sweep_{args.plot}.png" if grids and args.plot else ""))
    if result.interrupted:
        print("emc-cosim sweep: interrupted; finished runs are kept, --resume goes on", file=sys.stderr)
        return 130
    return 1 if result.n_failed else 0


def _report(args: argparse.Namespace) -> int:
    from .report import run_report

    out = Path(args.out) if args.out else Path("report")
    summary = run_report(out, seeds=args.seeds, quick=args.quick, workers=args.workers,
                         scheduler=args.scheduler, fmu_dir=args.fmu_dir, fmu_kind=args.fmu_kind)
    print(f"report in {out}/report.md ({summary['wall_time_s']:.0f} s, {summary['seeds']} seed(s))")
    for key in ("rmse_emc", "rmse_pi", "rmse_ratio", "critical_tmax_euler", "critical_tmax_exact"):
        print(f"  {key:22s} {_fmt(summary.get(key))}")
    return 0


def _list(args: argparse.Namespace) -> int:
    for name, path in bundled().items():
        try:
            description = load(path).description
        except ScenarioError as exc:
            description = f"(invalid: {exc})"
        print(f"{name:24s} {description}")
    return 0


def _fmu_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fmu-kind", choices=FMU_KINDS,
                   help="which kind of the bundled FMUs to load: python (pythonfmu) or native (C);"
                        " default: the scenario's master.fmu_kind, else python")
    p.add_argument("--fmu-dir", type=Path,
                   help="the folder holding the bundled FMUs of that kind (built if stale)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="emc-cosim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="closed loop of the plain models, no FMU")
    demo.add_argument("--duration", type=float, default=10.0, help="s (default 10)")
    demo.add_argument("--tmin", type=float, default=c.TS_NOMINAL_RANGE_S[0], help="s (default 0.01)")
    demo.add_argument("--tmax", type=float, default=c.TS_NOMINAL_RANGE_S[1], help="s (default 0.03)")
    demo.add_argument("--seed", type=int, default=1)
    demo.add_argument("--discretization", choices=("euler", "exact"), default="euler")
    demo.set_defaults(func=_demo)

    run = sub.add_parser("run", help="run a scenario (a bundled name or a TOML file)")
    run.add_argument("scenario", help="bundled scenario name (see 'emc-cosim list') or a .toml path")
    run.add_argument("--out", help="output folder (default runs/<scenario name>)")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario value by its dotted path, e.g. timing.max=0.15")
    run.add_argument("--no-plots", action="store_true", help="do not draw the PNG figures")
    run.add_argument("--progress", action="store_true",
                     help="print how far the run is (simulated time, steps) every 2 s")
    _fmu_options(run)
    run.add_argument("--max-wall-time", type=float,
                     help="stop the run after this many seconds of wall-clock time (an FMU call that"
                          " never returns ends the process 2 s later, results kept)")
    run.set_defaults(func=_run)

    sw = sub.add_parser("sweep", help="grids x seeds of runs on Dask (local cluster by default)")
    sw.add_argument("scenario", help="bundled scenario name or a .toml path")
    sw.add_argument("--grid", action="append", metavar="KEY=V1,V2,...",
                    help="a grid axis by dotted path, e.g. timing.max=0.05,0.1,0.15 (repeatable)")
    sw.add_argument("--seeds", type=int, default=1, help="seeds per grid point: seed, seed+1, ...")
    sw.add_argument("--out", help="output folder (default sweeps/<scenario>)")
    where = sw.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    where.add_argument("--scheduler", help="address of a running Dask scheduler, tcp://host:port")
    sw.add_argument("--resume", action="store_true", help="skip the runs already in sweep.csv")
    sw.add_argument("--set", action="append", metavar="KEY=VALUE", help="override for every run")
    sw.add_argument("--plot", default="rmse_tracking", help="metric to plot (default rmse_tracking)")
    sw.add_argument("--plot-axis", help="grid key on the x axis (default: the first --grid)")
    sw.add_argument("--keep-results", action="store_true", help="also keep each run's results.csv")
    sw.add_argument("--batch", type=int,
                    help="runs per Dask task (default: about 4 tasks per worker, at most 16 runs)")
    _fmu_options(sw)
    sw.add_argument("--max-wall-time", type=float, help="per-run wall-clock limit, s")
    sw.set_defaults(func=_sweep)

    rep = sub.add_parser("report", help="run the paper's experiments and write report.md")
    rep.add_argument("--out", help="output folder (default report/)")
    rep.add_argument("--seeds", type=int, help="seeds per study (default 10; 1 with --quick)")
    rep.add_argument("--quick", action="store_true", help="short runs, fewer grid points")
    where2 = rep.add_mutually_exclusive_group()
    where2.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    where2.add_argument("--scheduler", help="address of a running Dask scheduler")
    _fmu_options(rep)
    rep.set_defaults(func=_report)

    lst = sub.add_parser("list", help="the bundled scenarios")
    lst.set_defaults(func=_list)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ModelError, TimingError, ScenarioError, FMUError, SweepError, BuildError,
            ResultsError) as exc:
        print(f"emc-cosim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
