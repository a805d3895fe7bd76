"""Benchmark (not a test): the cost of one communication step of the EMC + DCMotor
co-simulation, three ways over the same FMUs and the same steps:

* the master (`cosim.master`, recording to results.csv and the network model on);
* the floor: a minimal hand-written loop of fmpy FMU2Slave calls (set y, r, y_valid; doStep;
  get u; set V; doStep; get omega_meas) -- the floor for any fmpy master;
* the plain models stepped directly in Python (what the FMI boundary itself costs).

Then how the cost grows with the number of motor/controller pairs and with run length, and
the peak memory of a 100 000-step run. Prints a table and writes bench/results.md.

    python bench/step_cost.py [--steps 20000] [--repeat 3] [--label after]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cosim.fmu import FMUFile, Slave
from cosim.master import Master
from cosim.paths import default_fmu_dir, ensure_built
from cosim.plain import closed_loop
from cosim.reference import PAPER_PROFILE
from cosim.scenario import load, validate
from emc_fmu import DCMotor, EMCController

HERE = Path(__file__).resolve().parent


def master_run(scenario, out: Path) -> dict:
    m = Master(scenario, out, plots=False)
    r = m.run()
    assert r.status == "ok", r.error
    return r.metrics


class _Pair:
    """EMCController and DCMotor instantiated and initialised, freed on exit."""

    def __init__(self, fmu_dir: Path):
        self.files = FMUFile(fmu_dir / "EMCController.fmu"), FMUFile(fmu_dir / "DCMotor.fmu")
        self.ctrl, self.motor = Slave(self.files[0], "ctrl"), Slave(self.files[1], "motor")
        for s in (self.ctrl, self.motor):
            s.setup(0.0)
            s.enter_initialization()
            s.exit_initialization()
        cv, mv = self.files[0].variables, self.files[1].variables
        self.vr = {n: cv[n].value_reference for n in ("y", "r", "y_valid", "u")}
        self.vr.update({n: mv[n].value_reference for n in ("V", "omega_meas")})

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.ctrl.free()
        self.motor.free()
        for f in self.files:
            f.close()


def _timed(times: np.ndarray, step) -> float:
    y = 0.0
    start = time.perf_counter()
    for k in range(len(times) - 1):
        t = float(times[k])
        y = step(t, float(times[k + 1]) - t, y)
    return time.perf_counter() - start


def floor_loop(fmu_dir: Path, times: np.ndarray) -> float:
    with _Pair(fmu_dir) as p:
        cs, ms, vr = p.ctrl._slave, p.motor._slave, p.vr
        y_r, valid, u_vr, v_vr, w_vr = [vr["y"], vr["r"]], [vr["y_valid"]], [vr["u"]], [vr["V"]], [vr["omega_meas"]]

        def step(t, h, y):
            cs.setReal(y_r, [y, PAPER_PROFILE(t)])
            cs.setBoolean(valid, [True])
            cs.doStep(t, h)
            ms.setReal(v_vr, [cs.getReal(u_vr)[0]])
            ms.doStep(t, h)
            return ms.getReal(w_vr)[0]
        return _timed(times, step)


def raw_floor_loop(fmu_dir: Path, times: np.ndarray) -> float:
    """The same loop through cosim.fmu's ctypes fast path (what the master uses)."""
    with _Pair(fmu_dir) as p:
        vr = p.vr
        c_set, c_step = p.ctrl.raw_setter("Real", [vr["y"], vr["r"]]), p.ctrl.raw_do_step()
        c_get = p.ctrl.raw_getter("Real", [vr["u"]])
        m_set, m_step = p.motor.raw_setter("Real", [vr["V"]]), p.motor.raw_do_step()
        m_get = p.motor.raw_getter("Real", [vr["omega_meas"]])

        def step(t, h, y):
            c_set([y, PAPER_PROFILE(t)])
            c_step(t, h)
            m_set([c_get()[0]])
            m_step(t, h)
            return m_get()[0]
        return _timed(times, step)


STUB_CHILD = """
import json, sys, tempfile
from ctypes import c_double, c_int
from cosim import fmu as F
from cosim.master import Master
from cosim.scenario import load

def getter(self, typ, vrs):
    buf = ((c_double if typ == "Real" else c_int) * len(vrs))(*([0.123456789012345] * len(vrs)))
    return lambda: buf

F.Slave.raw_getter = getter
F.Slave.raw_setter = lambda self, typ, vrs: (lambda values: None)
F.Slave.raw_do_step = lambda self: (lambda t, h: None)
sc = load("motor_emc", [f"duration={sys.argv[1]}", "output.record=[]"])
best = 1e9
for _ in range(3):
    with tempfile.TemporaryDirectory() as d:
        m = Master(sc, d, plots=False)
        m.run()
        best = min(best, m.loop_wall_s / (len(m.times) - 1))
print(json.dumps(best))
"""


def master_own_work(duration: float) -> float:
    """The master's loop with every FMI call replaced by a no-op (in a child process)."""
    run = subprocess.run([sys.executable, "-c", STUB_CHILD, str(duration)], capture_output=True,
                         text=True, check=True)
    return json.loads(run.stdout.strip().splitlines()[-1])


def plain_loop(times: np.ndarray) -> float:
    start = time.perf_counter()
    closed_loop(EMCController(), DCMotor(), times, PAPER_PROFILE)
    return time.perf_counter() - start


def pairs_scenario(n: int, duration: float, step: float) -> dict:
    """n independent EMC + DCMotor pairs in one co-simulation."""
    data = {"name": f"pairs_{n}", "duration": duration, "seed": 1,
            "timing": {"kind": "uniform", "min": step / 2, "max": 1.5 * step},
            "instances": {}, "connections": [], "signals": [],
            "metrics": {"tracking": [], "model_error": [], "command": []}}
    for i in range(n):
        data["instances"][f"ctrl{i}"] = {"fmu": "EMCController", "role": "controller"}
    for i in range(n):
        data["instances"][f"motor{i}"] = {"fmu": "DCMotor", "role": "plant", "substep_flag": "sample"}
        data["connections"] += [
            {"from": f"motor{i}.omega_meas", "to": f"ctrl{i}.y", "link": "sensor", "valid": f"ctrl{i}.y_valid"},
            {"from": f"ctrl{i}.u", "to": f"motor{i}.V", "link": "actuator"}]
        data["signals"].append({"kind": "steps", "to": f"ctrl{i}.r", "steps": [[0.0, 6.0], [duration / 2, -4.0]]})
        data["metrics"]["tracking"].append([f"ctrl{i}.y_bar", f"motor{i}.omega_meas"])
        data["metrics"]["model_error"].append(f"ctrl{i}.e_m")
    return data


MEMORY_CHILD = """
import json, resource, sys, tempfile
from cosim.master import Master
from cosim.scenario import load
steps = int(sys.argv[1])
sc = load("motor_emc", ["timing.kind=fixed", "timing.step=0.001", f"duration={steps * 0.001}"])
with tempfile.TemporaryDirectory() as d:
    r = Master(sc, d, plots=False).run()
print(json.dumps({"status": r.status, "n_steps": r.metrics["n_steps"],
                  "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def peak_memory(steps: int) -> dict:
    run = subprocess.run([sys.executable, "-c", MEMORY_CHILD, str(steps)], capture_output=True, text=True,
                         check=True)
    return json.loads(run.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20000, help="steps of the per-step comparison")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--label", default="", help="a label for this measurement (e.g. before/after)")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    fmu_dir = default_fmu_dir()
    ensure_built(fmu_dir)
    duration = args.steps * 0.02
    work = Path(tempfile.mkdtemp(prefix="bench_step_"))
    sc = load("motor_emc", [f"duration={duration}", "output.record=[]"])
    rows = {"master": [], "floor": [], "raw": [], "plain": []}
    loop_metrics = None
    for _ in range(args.repeat):                 # interleaved, best of each: the VM is noisy
        loop_metrics = master_run(sc, work / "m")
        rows["master"].append(loop_metrics["loop_wall_s"] / loop_metrics["n_steps"])
        times = np.loadtxt(work / "m" / "results.csv", delimiter=",", skiprows=1, usecols=(0, 1))
        t_all = np.append(times[:, 0], times[-1, 0] + times[-1, 1])
        rows["floor"].append(floor_loop(fmu_dir, t_all) / (len(t_all) - 1))
        rows["raw"].append(raw_floor_loop(fmu_dir, t_all) / (len(t_all) - 1))
        rows["plain"].append(plain_loop(t_all) / (len(t_all) - 1))
    best = {k: min(v) for k, v in rows.items()}
    own = master_own_work(duration)
    n = loop_metrics["n_steps"]
    sim_per_step = duration / n

    scaling = []
    for pairs in (1, 2, 4, 8):
        data = pairs_scenario(pairs, 40.0, 0.02)
        scp = validate(data, work / f"pairs{pairs}.toml")
        best_pairs = min(master_run(scp, work / f"p{pairs}")["loop_wall_s"] for _ in range(3))
        scaling.append((pairs, best_pairs / master_run(scp, work / f"p{pairs}")["n_steps"]))
    length = []
    for dur in (20.0, 40.0, 80.0, 160.0):
        scl = load("motor_emc", [f"duration={dur}", "output.record=[]"])
        runs = [master_run(scl, work / f"l{dur}") for _ in range(3)]
        length.append((dur, runs[0]["n_steps"], min(r["loop_wall_s"] for r in runs)))
    mem = [peak_memory(s) for s in (10_000, 100_000)]

    us = lambda x: f"{x * 1e6:.1f}"   # noqa: E731
    lines = [
        f"## Step cost{(' — ' + args.label) if args.label else ''}",
        "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()};"
        f" motor_emc, Ts uniform in [10, 30] ms, {n} steps, best of {args.repeat}."
        f" Reproduce: `python bench/step_cost.py --steps {args.steps} --repeat {args.repeat}`.",
        "",
        "| loop | µs per step | × floor | steps/s | real-time factor |",
        "|---|---|---|---|---|",
    ]
    for key, label in (("master", "master (recording + network model on)"),
                       ("floor", "minimal fmpy FMU2Slave loop (the floor)"),
                       ("raw", "the same minimal loop through cosim.fmu's ctypes fast path"),
                       ("plain", "plain models in Python, no FMI")):
        x = best[key]
        lines.append(f"| {label} | {us(x)} | {x / best['floor']:.2f} | {1 / x:,.0f} | {sim_per_step / x:,.0f} |")
    lines += [
        "",
        f"Breakdown of the master's step: its own work (the same loop with every FMI call a no-op,"
        f" measured in a child process) {us(own)} µs, so {us(best['master'] - own)} µs"
        f" ({(best['master'] - own) / best['master']:.0%}) are in FMI calls. fmpy's FMU2Slave"
        f" wrappers cost {us(best['floor'] - best['raw'])} µs per step over direct ctypes calls; the"
        f" FMI boundary as a whole costs {us(best['raw'] - best['plain'])} µs per step over the plain"
        " models (pythonfmu converting every call to and from Python).",
        "",
        "Instances (EMC + DCMotor pairs, Ts uniform in [10, 30] ms, 40 s, metrics on every pair;"
        " best of 3):",
        "",
        "| pairs | µs per step | µs per step and pair |",
        "|---|---|---|",
    ] + [f"| {p} | {us(c)} | {us(c / p)} |" for p, c in scaling] + [
        "",
        "Run length (motor_emc, best of 3):",
        "",
        "| simulated s | steps | loop wall time (s) | µs per step |",
        "|---|---|---|---|",
    ] + [f"| {d:g} | {s} | {w:.2f} | {us(w / s)} |" for d, s, w in length] + [
        "",
        "Peak resident memory of a whole run (a child process; results streamed to disk):",
        "",
        "| steps | peak RSS (MB) |",
        "|---|---|",
    ] + [f"| {m['n_steps']:,} | {m['maxrss_mb']:.0f} |" for m in mem] + [""]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        path = HERE / "results.md"
        old = path.read_text() if path.exists() else "# Benchmarks of the co-simulation\n\n"
        path.write_text(old + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
