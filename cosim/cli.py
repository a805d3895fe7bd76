"""Command line: ``emc-cosim`` (also ``python -m cosim``)."""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from emc_fmu import DCMotor, EMCController, EMCParams, constants as c
from emc_fmu.errors import ModelError

from .plain import closed_loop
from .reference import PAPER_PROFILE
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
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ModelError, TimingError) as exc:
        print(f"emc-cosim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
