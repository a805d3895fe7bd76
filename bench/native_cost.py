"""Benchmark (not a test): the step cost of `emc-cosim run motor_emc` on native and on pythonfmu
FMUs, and of a bare ctypes loop making the same FMI calls on each, side by side in one run.

For each kind of FMU, interleaved, ``--repeat`` times:

* **the CLI as a user runs it**: ``emc-cosim run motor_emc --fmu-kind KIND --no-plots --set
  duration=D`` in a subprocess, default recording on; the per-step cost is the master's loop
  time from its metrics.json (``loop_wall_s / n_steps``), and the command's whole wall time
  is reported too;
* **the floor**: the same FMI calls on the same FMUs and the same steps (the communication
  points of that run, read back from its results.csv), from a loop in Python that calls the
  FMI functions through ctypes with every argument array allocated once: per step the
  controller's setReal(y, r), doStep, getReal(every controller output the run records), the
  motor's setReal(V), doStep, getReal(every motor output the run records). It is what any
  Python master must pay at least.

and, for the native kind, the same calls from a C program (``bench/c_step_loop.c``, best of
its repeats): what the native FMUs themselves cost, with no Python around them.

Medians are reported (the VM is noisy). Writes a section of bench/results.md.

    python bench/native_cost.py [--duration 400] [--repeat 5] [--no-write]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

from cosim.fmu import FMUFile, Slave
from cosim.paths import default_fmu_dir, ensure_built
from cosim.reference import PAPER_PROFILE

HERE = Path(__file__).resolve().parent
KINDS = ("python", "native")


def cli_run(kind: str, duration: float, out: Path) -> dict:
    """`emc-cosim run motor_emc` as a user runs it; its metrics and the command's wall time."""
    cmd = [sys.executable, "-m", "cosim", "run", "motor_emc", "--fmu-kind", kind, "--no-plots",
           "--set", f"duration={duration}", "--out", str(out)]
    start = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - start
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["fmu_kind"] == kind, metrics
    return {**metrics, "command_wall_s": wall}


def recorded(results: Path) -> tuple[np.ndarray, dict[str, list[str]]]:
    """The communication points of a run and, per instance, the outputs it recorded."""
    with open(results, newline="") as f:
        header = next(csv.reader(f))
    data = np.loadtxt(results, delimiter=",", skiprows=1, usecols=(0, 1))
    times = np.append(data[:, 0], data[-1, 0] + data[-1, 1])
    columns: dict[str, list[str]] = {}
    for col in header[2:]:
        inst, _, name = col.partition(".")
        columns.setdefault(inst, []).append(name)
    return times, columns


def floor_loop(fmu_dir: Path, times: np.ndarray, columns: dict[str, list[str]]) -> float:
    """Seconds per step of the bare ctypes loop (see the module docstring)."""
    files = FMUFile(fmu_dir / "EMCController.fmu"), FMUFile(fmu_dir / "DCMotor.fmu")
    ctrl, motor = Slave(files[0], "ctrl"), Slave(files[1], "motor")
    try:
        for s in (ctrl, motor):
            s.setup(float(times[0]))
            s.enter_initialization()
            s.exit_initialization()

        def outputs(slave, names):       # recorded columns that are outputs of the FMU
            v = slave.fmu.variables
            return [n for n in names if n in v and v[n].causality == "output"]

        def vrs(slave, names):
            return [slave.fmu.variables[n].value_reference for n in names]
        c_set = ctrl.raw_setter("Real", [ctrl.fmu.variables[n].value_reference for n in ("y", "r")])
        c_step = ctrl.raw_do_step()
        c_names = outputs(ctrl, columns["ctrl"])
        c_get = ctrl.raw_getter("Real", vrs(ctrl, c_names))
        u_index = c_names.index("u")
        m_set = motor.raw_setter("Real", [motor.fmu.variables["V"].value_reference])
        m_step = motor.raw_do_step()
        m_names = outputs(motor, columns["motor"])
        m_get = motor.raw_getter("Real", vrs(motor, m_names))
        w_index = m_names.index("omega_meas")
        y, t_list = 0.0, times.tolist()
        start = time.perf_counter()
        for k in range(len(t_list) - 1):
            t = t_list[k]
            h = t_list[k + 1] - t
            c_set((y, PAPER_PROFILE(t)))
            c_step(t, h)
            m_set((c_get()[u_index],))
            m_step(t, h)
            y = m_get()[w_index]
        return (time.perf_counter() - start) / (len(t_list) - 1)
    finally:
        ctrl.free()
        motor.free()
        for f in files:
            f.close()


def c_loop(fmu_dir: Path, times: np.ndarray, columns: dict[str, list[str]], work: Path) -> float:
    """Seconds per step of bench/c_step_loop.c on the native FMUs (best of 5 passes)."""
    from fmpy import read_model_description

    from emc_fmu.statusshim import SHIM_DIR

    exe = work / "c_step_loop"
    if not exe.exists():
        subprocess.run(["gcc", "-O2", f"-I{SHIM_DIR / 'include'}", "-o", str(exe),
                        str(HERE / "c_step_loop.c"), "-ldl"], check=True)
    args = []
    for name in ("EMCController", "DCMotor"):
        d = work / name
        if not d.exists():
            with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as z:
                z.extractall(d)
        args += [str(d), read_model_description(str(fmu_dir / f"{name}.fmu")).guid]
    (work / "times.bin").write_bytes(times.astype("<f8").tobytes())
    with FMUFile(fmu_dir / "EMCController.fmu") as cf, FMUFile(fmu_dir / "DCMotor.fmu") as mf:
        cv, mv = cf.variables, mf.variables
        c_names = [n for n in columns["ctrl"] if n in cv and cv[n].causality == "output"]
        m_names = [n for n in columns["motor"] if n in mv and mv[n].causality == "output"]
        vrs = lambda v, names: ",".join(str(v[n].value_reference) for n in names)  # noqa: E731
        args += [str(work / "times.bin"), str(cv["y"].value_reference), str(cv["r"].value_reference),
                 vrs(cv, c_names), vrs(mv, m_names), str(c_names.index("u")),
                 str(m_names.index("omega_meas")), str(mv["V"].value_reference), "5"]
    run = subprocess.run([str(exe), *args], check=True, capture_output=True, text=True)
    return float(run.stdout.strip()) * 1e-9


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=400.0, help="simulated s per run")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    dirs = {k: default_fmu_dir(k) for k in KINDS}
    for k in KINDS:
        ensure_built(dirs[k], kind=k)
    rows: dict[str, dict[str, list[float]]] = {k: {"cli": [], "floor": [], "command": []}
                                               for k in KINDS}
    n_steps, c_native = 0, []
    with tempfile.TemporaryDirectory(prefix="bench_native_") as tmp:
        for _ in range(args.repeat):
            for kind in KINDS:              # interleaved: the VM's noise hits both alike
                out = Path(tmp) / kind
                m = cli_run(kind, args.duration, out)
                n_steps = m["n_steps"]
                rows[kind]["cli"].append(m["loop_wall_s"] / m["n_steps"])
                rows[kind]["command"].append(m["command_wall_s"])
                times, columns = recorded(out / "results.csv")
                rows[kind]["floor"].append(floor_loop(dirs[kind], times, columns))
                if kind == "native":
                    c_native.append(c_loop(dirs[kind], times, columns, Path(tmp)))
    med = {k: {key: statistics.median(v) for key, v in r.items()} for k, r in rows.items()}
    us = lambda x: f"{x * 1e6:.1f}"   # noqa: E731
    lines = [
        "## Step cost — native C FMUs against pythonfmu FMUs",
        "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()};"
        f" motor_emc (Ts uniform in [10, 30] ms), {args.duration:g} simulated s = {n_steps} steps per"
        f" run, default recording; the two kinds interleaved, median of {args.repeat}. Reproduce:"
        f" `python bench/native_cost.py --duration {args.duration:g} --repeat {args.repeat}`.",
        "",
        "| loop | pythonfmu FMUs, µs per step | native FMUs, µs per step | native / pythonfmu |",
        "|---|---|---|---|",
    ]
    for key, label in (("cli", "`emc-cosim run motor_emc` (its loop_wall_s / n_steps)"),
                       ("floor", "bare ctypes loop, the same 6 FMI calls per step")):
        p, n = med["python"][key], med["native"][key]
        lines.append(f"| {label} | {us(p)} | {us(n)} | {n / p:.2f} |")
    own = {k: med[k]["cli"] - med[k]["floor"] for k in KINDS}
    c_med = statistics.median(c_native)
    lines += [
        f"| the same 6 calls from C (bench/c_step_loop.c) | – | {c_med * 1e6:.3f} | |",
        f"| the master's own work (the two rows' difference) | {us(own['python'])} |"
        f" {us(own['native'])} | |",
        "",
        f"Whole command (start-up, loading, the run, metrics; median wall time):"
        f" pythonfmu {med['python']['command']:.2f} s, native {med['native']['command']:.2f} s.",
        f"The FMU side of a step (the floor) is {us(med['python']['floor'])} µs with pythonfmu"
        f" and {us(med['native']['floor'])} µs native ({med['python']['floor'] / med['native']['floor']:.1f}×"
        f" less); with native FMUs the master's own Python work is"
        f" {own['native'] / med['native']['cli']:.0%} of the run's step. From C the native step"
        f" costs {c_med * 1e9:.0f} ns ({1 / c_med:,.0f} steps/s): of the ctypes loop's"
        f" {us(med['native']['floor'])} µs, {(med['native']['floor'] - c_med) / med['native']['floor']:.0%}"
        " is Python and ctypes calling.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        path = HERE / "results.md"
        path.write_text(path.read_text() + "\n" + text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
