"""Benchmark (not a test): what the status shim costs per step. The minimal EMC + DCMotor loops
of step_cost.py over FMUs built with and without the shim, interleaved, best of --repeat.

    python bench/shim_cost.py [--steps 20000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from step_cost import floor_loop, raw_floor_loop  # noqa: E402

from emc_fmu.build import build  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    times = np.cumsum(np.r_[0.0, np.random.default_rng(1).uniform(0.01, 0.03, args.steps)])
    with tempfile.TemporaryDirectory() as tmp:
        dirs = {"with the shim": Path(tmp) / "on", "pythonfmu's binary alone": Path(tmp) / "off"}
        build(dirs["with the shim"], names=("EMCController", "DCMotor"), shim="on")
        build(dirs["pythonfmu's binary alone"], names=("EMCController", "DCMotor"), shim="off")
        best: dict[tuple[str, str], float] = {}
        for _ in range(args.repeat):
            for label, d in dirs.items():
                for loop, fn in (("fmpy FMU2Slave loop", floor_loop),
                                 ("cosim.fmu ctypes loop", raw_floor_loop)):
                    us = fn(d, times) / args.steps * 1e6
                    best[label, loop] = min(best.get((label, loop), float("inf")), us)
    print(f"| loop | {' | '.join(dirs)} |\n|---|---|---|")
    for loop in ("fmpy FMU2Slave loop", "cosim.fmu ctypes loop"):
        print(f"| {loop} | " + " | ".join(f"{best[label, loop]:.1f} µs" for label in dirs) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
