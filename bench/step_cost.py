"""Benchmark (not a test): the cost of one communication step of motor_emc (EMCController +
DCMotor) through the master, against the floor of any Python master and two other co-simulation
routes, on both kinds of FMU, in one run; writes bench/results.md (the figures, and what each is).

    python bench/step_cost.py [--repeat 7] [--no-write] [--duration 420] [--memory-steps 10000000]

Each repeat runs every loop once, kind after kind, so the machine's noise hits them alike:
`emc-cosim run` in a subprocess; the floor (bare ctypes loops over that run's points); an
fmucontainer FMU of the two in fmpy and libcosim (bench/step_cost_children.py, in child
processes); then the number of pairs; the peak memory of one long run (its results.csv,
~330 bytes a step, deleted afterwards).
"""

from __future__ import annotations

import argparse
import csv
import ctypes
import datetime
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from step_cost_children import FMUS, STEP, agreement, build_container, c_loop, peak_memory

HERE = Path(__file__).resolve().parent
KINDS = ("python", "native")
FIXED = ("--set", "timing.kind=fixed", "--set", f"timing.step={STEP}")
NPY = ("--set", "output.format=npy")
PAIRS = (1, 2, 4, 8)


# ------------------------------------------------------------------ the master, as a user runs it
def emc_cosim() -> list[str]:
    exe = Path(sys.executable).with_name("emc-cosim")      # the console script, not a shim
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "cosim"]


def cli_run(kind: str, duration: float, out: Path, extra=()) -> dict:
    cmd = emc_cosim() + ["run", "motor_emc", "--fmu-kind", kind, "--no-plots", "--set",
                         f"duration={duration:g}", "--out", str(out), *extra]
    start = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    wall = time.perf_counter() - start
    m = json.loads((out / "metrics.json").read_text())
    if m["status"] != "ok" or m["fmu_kind"] != kind:
        raise RuntimeError(f"{' '.join(cmd)}: {m}")
    return {"loop": m["loop_wall_s"] / m["n_steps"], "command": wall, "n_steps": m["n_steps"]}


def recorded(results: Path) -> tuple[list[str], dict[str, np.ndarray]]:
    with open(results, newline="") as f:
        header = next(csv.reader(f))
    data = np.loadtxt(results, delimiter=",", skiprows=1, ndmin=2)
    return header, {h: data[:, i] for i, h in enumerate(header)}


def recorded_outputs(header: list[str], fmu_dir: Path) -> dict[str, list[str]]:
    """Per instance, the outputs of its FMU that the run recorded, in the results' order."""
    from cosim.fmu import FMUFile

    out = {}
    for inst, name in FMUS:
        with FMUFile(fmu_dir / f"{name}.fmu") as f:
            names = [c.split(".", 1)[1] for c in header if c.startswith(inst + ".")]
            out[inst] = [n for n in names if n in f.variables and f.variables[n].causality == "output"]
    return out


# ------------------------------------------------------------------ the floor
class _Raw(ctypes._CFuncPtr):
    """A C function pointer without prototype (argtypes None): ctypes converts no argument."""

    _flags_ = ctypes._FUNCFLAG_CDECL
    _restype_ = ctypes.c_int


def _calls(slave, inputs: list[str], outputs: list[str], raw: bool = False) -> tuple:
    """fmi2SetReal, fmi2DoStep, fmi2GetReal of ``slave``, its component, arrays allocated once.
    ``raw``: the same C functions without fmpy's prototypes, the component and the sizes ready
    ctypes objects, so that ctypes converts no argument (as cosim/binding.py sets them up)."""
    from ctypes import c_double, c_size_t, c_uint, c_void_p, cast

    fns, var = slave._slave._functions, slave.fmu.variables
    vr = lambda names: (c_uint * len(names))(*(var[n].value_reference for n in names))  # noqa: E731
    fn = lambda name: _Raw(cast(fns[name], c_void_p).value) if raw else fns[name]  # noqa: E731
    size = c_size_t if raw else int
    comp = c_void_p(slave._slave.component) if raw else slave._slave.component
    return (fn("fmi2SetReal"), fn("fmi2DoStep"), fn("fmi2GetReal"), comp,
            vr(inputs), (c_double * len(inputs))(), size(len(inputs)),
            vr(outputs), (c_double * len(outputs))(), size(len(outputs)))


def floor_loop(fmu_dir: Path, col: dict, outputs: dict, raw: bool = False) -> tuple[float, bool]:
    """Seconds per step of the bare loop over the run's points, and whether its last controller
    outputs are the run's last row, bit for bit."""
    from cosim.fmu import FMUFile, Slave

    files = [FMUFile(fmu_dir / f"{name}.fmu") for _, name in FMUS]
    slaves = [Slave(f, inst) for f, (inst, _) in zip(files, FMUS)]
    try:
        for s in slaves:
            s.setup(float(col["time"][0]))
            s.enter_initialization()
            s.exit_initialization()
        c = _calls(slaves[0], ["y", "r"], outputs["ctrl"], raw)
        m = _calls(slaves[1], ["V"], outputs["motor"], raw)
        times = np.append(col["time"], col["time"][-1] + col["interval"][-1]).tolist()
        seconds = _floor(c, m, times, col["ctrl.r"].tolist(), outputs["ctrl"].index("u"),
                         outputs["motor"].index("omega_meas"))
        same = all(c[8][i] == col[f"ctrl.{n}"][-1] for i, n in enumerate(outputs["ctrl"]))
        return seconds / (len(times) - 1), same
    finally:
        for s in slaves:
            s.free()
        for f in files:
            f.close()


def _floor(c, m, times: list, refs: list, iu: int, iw: int) -> float:
    """The loop itself: t and h refilled into ctypes doubles (which fmpy's prototypes take as
    they are, and prototype-less calls need)."""
    c_set, c_step, c_get, cc, c_vi, c_in, c_ni, c_vo, c_out, c_no = c
    m_set, m_step, m_get, mc, m_vi, m_in, m_ni, m_vo, m_out, m_no = m
    t_arg, h_arg, true = ctypes.c_double(), ctypes.c_double(), ctypes.c_int(1)
    if m_get(mc, m_vo, m_no, m_out) > 1:
        raise RuntimeError("fmi2GetReal failed")
    y = m_out[iw]
    start = time.perf_counter()
    for k in range(len(times) - 1):
        t = t_arg.value = times[k]
        h_arg.value = times[k + 1] - t
        c_in[0] = y
        c_in[1] = refs[k]
        if c_set(cc, c_vi, c_ni, c_in) > 1 or c_step(cc, t_arg, h_arg, true) > 1 \
                or c_get(cc, c_vo, c_no, c_out) > 1:
            raise RuntimeError(f"a controller call failed at t = {t}")
        m_in[0] = c_out[iu]
        if m_set(mc, m_vi, m_ni, m_in) > 1 or m_step(mc, t_arg, h_arg, true) > 1 \
                or m_get(mc, m_vo, m_no, m_out) > 1:
            raise RuntimeError(f"a motor call failed at t = {t}")
        y = m_out[iw]
    return time.perf_counter() - start


def child(route: str, *args) -> dict:
    """One route in a child process (its own interpreter, as our master's command has)."""
    cmd = [sys.executable, str(HERE / "step_cost_children.py"), route, *map(str, args)]
    start = time.perf_counter()
    run = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return {**json.loads(run.stdout.strip().splitlines()[-1]), "process": time.perf_counter() - start}


# ------------------------------------------------------------------ pairs
def pairs_scenario(n: int, duration: float) -> dict:
    """n independent EMC + DCMotor pairs in one co-simulation, native FMUs."""
    r = range(n)
    return {"name": f"pairs_{n}", "duration": duration, "seed": 1, "master": {"fmu_kind": "native"},
            "timing": {"kind": "uniform", "min": 0.01, "max": 0.03},
            "instances": {**{f"ctrl{i}": {"fmu": "EMCController", "role": "controller"} for i in r},
                          **{f"motor{i}": {"fmu": "DCMotor", "role": "plant", "substep_flag": "sample"} for i in r}},
            "connections": [c for i in r for c in (
                {"from": f"motor{i}.omega_meas", "to": f"ctrl{i}.y", "link": "sensor", "valid": f"ctrl{i}.y_valid"},
                {"from": f"ctrl{i}.u", "to": f"motor{i}.V", "link": "actuator"})],
            "signals": [{"kind": "steps", "to": f"ctrl{i}.r", "steps": [[0.0, 6.0], [5.0, -4.0]]} for i in r],
            "metrics": {"tracking": [[f"ctrl{i}.y_bar", f"motor{i}.omega_meas"] for i in r],
                        "model_error": [f"ctrl{i}.e_m" for i in r], "command": []}}


def pairs_run(n: int, duration: float, work: Path) -> float:
    from cosim.master import Master
    from cosim.scenario import validate

    r = Master(validate(pairs_scenario(n, duration), work / f"pairs_{n}.toml"), work / f"pairs_{n}",
               plots=False).run()
    if r.status != "ok":
        raise RuntimeError(r.error)
    return r.metrics["loop_wall_s"] / r.metrics["n_steps"]


# ------------------------------------------------------------------ the run
def one_repeat(kind: str, fmu_dir: Path, duration: float, work: Path, setup: dict, rows: dict) -> None:
    """Every loop once for ``kind``, figures appended to ``rows[(kind, key)]``."""
    got = {}
    for name, extra in (("uniform", ()), ("npy", NPY), ("fixed", FIXED)):
        got.update({f"{name}_{k}": v for k, v in cli_run(kind, duration, work / f"{kind}_{name}", extra).items()})
    _, col = recorded(work / f"{kind}_uniform" / "results.csv")
    got["floor"], got["floor_same"] = floor_loop(fmu_dir, col, setup["outputs"])
    got["floor_raw"], got["floor_raw_same"] = floor_loop(fmu_dir, col, setup["outputs"], raw=True)
    if kind == "native":                 # the same calls from C: the FMUs' own cost
        times = np.append(col["time"], col["time"][-1] + col["interval"][-1])
        got["c_loop"] = c_loop(fmu_dir, times, setup["outputs"], work)
    outs = [f"{i}.{n}" for i, _ in FMUS for n in setup["outputs"][i]]
    npy = work / f"{kind}_container.npy"
    got.update({f"container_{k}": v for k, v in
                child("container", setup["container"][kind], duration, json.dumps(outs), npy).items()})
    got.update({f"libcosim_{k}": v for k, v in
                child("libcosim", fmu_dir, duration, json.dumps(setup["outputs"])).items()})
    _, col_fixed = recorded(work / f"{kind}_fixed" / "results.csv")
    got.update(ratio=got["uniform_loop"] / got["floor"], ratio_raw=got["uniform_loop"] / got["floor_raw"],
               agreement=agreement(npy, col_fixed),
               container_ratio=got["fixed_loop"] / got["container_sim"],
               libcosim_ratio=got["fixed_loop"] / got["libcosim_sim"],
               gs_omega=float(col_fixed["motor.omega"][1]), libcosim_omega=got["libcosim_omega"][1])
    for key, value in got.items():                                 # (omegas at t = 20 ms)
        rows.setdefault((kind, key), []).append(value)


def measure(args, work: Path) -> tuple[dict, dict]:
    from cosim.paths import default_fmu_dir, ensure_built

    dirs = {k: default_fmu_dir(k) for k in KINDS}
    for kind in KINDS:                       # built if missing; one warm-up run each, not counted
        ensure_built(dirs[kind], kind=kind)
        cli_run(kind, args.duration, work / f"{kind}_warm")
    header, _ = recorded(work / "python_warm" / "results.csv")
    setup: dict = {"outputs": recorded_outputs(header, dirs["python"]), "n_columns": len(header),
                   "container": {}, "build_s": {}}
    for kind in KINDS:
        path, built = build_container(dirs[kind], work / f"container_{kind}", setup["outputs"])
        setup["container"][kind], setup["build_s"][kind] = path, built
    rows: dict = {}
    setup["source"] = source_state()
    for _ in range(args.repeat):
        for kind in KINDS:
            one_repeat(kind, dirs[kind], args.duration, work, setup, rows)
        for n in PAIRS:
            rows.setdefault(("native", f"pairs{n}"), []).append(pairs_run(n, args.pairs_duration, work))
    cmd = emc_cosim() + ["run", "motor_emc", "--fmu-kind", "native", "--no-plots", *FIXED,
                         "--set", f"duration={args.memory_steps * STEP:g}", "--out", str(work / "memory")]
    setup["memory"] = peak_memory(cmd, work / "memory")
    return rows, setup


# ------------------------------------------------------------------ the report
def _med(rows, kind, key) -> float:
    return statistics.median(rows[(kind, key)])


def _cell(rows, kind, key, scale=1e6, fmt=".1f") -> str:
    return f"{_med(rows, kind, key) * scale:{fmt}} ({min(rows[(kind, key)]) * scale:{fmt}})"


def table(rows: dict, spec: list[tuple]) -> list[str]:
    out = ["| measured: median (min) over the repeats | pythonfmu FMUs | native FMUs |", "|---|---|---|"]
    for label, key, scale, fmt in spec:
        out.append(f"| {label} | " + " | ".join(_cell(rows, k, key, scale, fmt) if (k, key) in rows
                                                else "–" for k in KINDS) + " |")
    return out


def goals(rows: dict, mem: dict) -> list[str]:
    """The planners' goals: PASS/FAIL from the medians, and said when the mins disagree."""
    med, low = (lambda k, key: _med(rows, k, key)), (lambda k, key: min(rows[(k, key)]))
    # the fair floor makes the calls as the master does (prototype-less: no per-call conversion)
    ratio = {"python": (med("python", "ratio_raw"),
                        low("python", "uniform_loop") / low("python", "floor_raw"))}
    fmpy_floor = med("python", "ratio")
    cont = (med("native", "container_ratio"), low("native", "fixed_loop") / low("native", "container_sim"))
    sps = (1 / med("native", "uniform_loop"), 1 / low("native", "uniform_loop"))
    lines = [
        ([x <= 1.2 for x in ratio["python"]], "pythonfmu FMUs, Ts uniform in [10, 30] ms: master loop /"
         f" floor with prototype-less calls (the master's own way of calling) = {ratio['python'][0]:.2f}"
         f" (median of the repeats' ratios; {ratio['python'][1]:.2f} from the mins; {fmpy_floor:.2f}"
         " against the floor through fmpy's prototypes); goal ≤ 1.2"),
        ([x >= 50_000 for x in sps], f"native FMUs, Ts uniform in [10, 30] ms: master loop {sps[0]:,.0f}"
         f" steps/s (median; {sps[1]:,.0f} from the min); goal ≥ 50,000"),
        ([x <= 0.8 for x in cont], f"native FMUs, fixed 20 ms: master loop / fmucontainer route = {cont[0]:.2f}"
         f" (median of the repeats' ratios; {cont[1]:.2f} from the mins); goal ≤ 0.8"),
        ([mem["bound_mb"] < 200] * 2, f"peak RSS over {mem['steps']:,} steps, master + CSV writer process,"
         f" at most {mem['bound_mb']:.0f} MB (below); goal < 200 MB"),
    ]
    return [f"- **{'PASS' if ok else 'FAIL'}** — {text}" + (
        "" if ok == ok_min else f" (**{'PASS' if ok_min else 'FAIL'}** from the mins: within the noise)")
        for (ok, ok_min), text in lines]


def machine() -> str:
    from importlib.metadata import version

    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    pkgs = ", ".join(f"{p} {version(p)}" for p in ("fmpy", "fmu_manipulation_toolbox", "libcosimpy", "numpy"))
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()}, Python {platform.python_version()}, {pkgs}"


def source_state() -> str:
    """The commit measured, and the files of the master and the FMUs changed since."""
    git = lambda *a: subprocess.run(["git", *a], cwd=HERE.parent, capture_output=True, text=True).stdout  # noqa: E731
    dirty = [line[3:] for line in git("status", "--porcelain", "cosim", "emc_fmu").splitlines()]
    return f"commit {git('rev-parse', '--short', 'HEAD').strip() or '?'}" + (
        f" with uncommitted changes to {', '.join(dirty)}" if dirty else "")


def report(rows: dict, setup: dict, args, minutes: float) -> str:
    n, nf = int(_med(rows, "python", "uniform_n_steps")), int(_med(rows, "python", "fixed_n_steps"))
    mem = setup["memory"]
    cmd = "python bench/step_cost.py" + "".join(
        f" --{k.replace('_', '-')} {getattr(args, k):g}" for k, v in DEFAULTS.items() if getattr(args, k) != v)
    same = all(x for k in KINDS for key in ("floor_same", "floor_raw_same") for x in rows[(k, key)])
    lines = [
        "# Step cost of the co-simulation: the master, its floor, fmucontainer, libcosim", "",
        f"Reproduce: `{cmd}` from the project root ({minutes:.1f} min here). Written by that command on"
        f" {datetime.date.today().isoformat()}, on {setup['source']}; every number below was measured by"
        f" that run. Machine: {machine()}."
        f" The VM is noisy (±20 % between identical runs): each of the {args.repeat} repeats (after one"
        " warm-up run per kind) runs every loop once, kind after kind; each figure is the median over the"
        " repeats, the min in brackets; a ratio is taken within each repeat.", "",
        "motor_emc: EMCController + DCMotor, Gauss-Seidel. `emc-cosim run motor_emc --fmu-kind KIND"
        " --no-plots --set duration=D` in a subprocess, its default recording (results.csv,"
        f" {setup['n_columns']} columns, formatted by the master's writer process). µs per step of its"
        " loop = metrics.json loop_wall_s / n_steps: the stepping loop with the rows handed to its"
        " observers (metrics, results), no start-up.", "",
        "## The planners' goals", "", *goals(rows, mem), "",
        f"## The master against the floor: Ts uniform in [10, 30] ms, D = {args.duration:g} s = {n:,} steps", "",
        *table(rows, [("`emc-cosim run`: its loop, µs per step", "uniform_loop", 1e6, ".1f"),
                      ("`emc-cosim run`: the whole command, wall time, s", "uniform_command", 1, ".2f"),
                      ("`emc-cosim run … --set output.format=npy` (no CSV writer process): its loop, µs per step",
                       "npy_loop", 1e6, ".1f"),
                      ("the floor (below), µs per step", "floor", 1e6, ".1f"),
                      ("master loop (results.csv) / floor", "ratio", 1, ".2f"),
                      ("the floor with prototype-less calls (below), µs per step", "floor_raw", 1e6, ".1f"),
                      ("master loop (results.csv) / that floor", "ratio_raw", 1, ".2f"),
                      ("the same six calls from C (`bench/c_step_loop.c`, native only), µs per step",
                       "c_loop", 1e6, ".3f")]), "",
        "The floor: the run's communication points (its results.csv) replayed by a bare Python loop, per"
        f" step ctrl fmi2SetReal(y, r), fmi2DoStep, fmi2GetReal of the {len(setup['outputs']['ctrl'])}"
        " controller outputs the run records, motor fmi2SetReal(V), fmi2DoStep, fmi2GetReal of its"
        f" {len(setup['outputs']['motor'])}: the C function pointers of `Slave(...)._slave._functions`"
        " called directly through ctypes with fmpy's prototypes (each call converts its arguments),"
        " arrays allocated once, t and h refilled into two ctypes doubles, every status checked. The floor"
        " with prototype-less calls: the same C functions cast to pointers without argtypes, called with"
        " ready ctypes objects (component, sizes too), as cosim/binding.py sets them up: ctypes converts"
        " nothing. The last controller outputs of both equal the run's last row bit for bit in every"
        f" repeat: {'yes' if same else 'NO'}.", "",
        *report_routes(rows, setup, nf), "",
        f"## Memory: `emc-cosim run motor_emc --fmu-kind native --no-plots {' '.join(FIXED)}"
        f" --set duration={args.memory_steps * STEP:g}`, {mem['steps']:,} steps, once", "",
        f"Peak RSS (VmHWM, polled every 0.2 s): master {mem['master_mb']:.1f} MB, CSV writer process"
        f" {mem['writer_mb']:.1f} MB; largest sampled sum of their RSS {mem['sum_mb']:.1f} MB; ru_maxrss"
        f" from wait4 {mem['rusage_mb']:.1f} MB (the larger of the two processes' true peaks: polling can"
        " miss the writer's last growth). At most master + the larger of the writer's and ru_maxrss ="
        f" {mem['bound_mb']:.1f} MB. Wall time {mem['wall']:.0f} s, loop {mem['loop'] / mem['steps'] * 1e6:.1f}"
        f" µs per step; results.csv {mem['csv_gb']:.2f} GB (deleted).", "",
        f"## n EMC + DCMotor pairs in one run: native, Ts uniform in [10, 30] ms, {args.pairs_duration:g} s,"
        " in-process `Master(...).run()`, results.csv and metrics on every pair", "",
        "| pairs | loop_wall_s / n_steps, µs: median (min) | µs per step and pair (median) |", "|---|---|---|",
        *[f"| {p} | {_cell(rows, 'native', f'pairs{p}')} | {_med(rows, 'native', f'pairs{p}') * 1e6 / p:.1f} |"
          for p in PAIRS]]
    return "\n".join(lines) + "\n"


def report_routes(rows: dict, setup: dict, nf: int) -> list[str]:
    probe = rows[("native", "container_probe")][-1]
    moved = sum(1 for a, b in zip(probe, probe[1:]) if a[1] != b[1])
    agree = max(rows[("python", "agreement")] + rows[("native", "agreement")])
    n_out = sum(len(v) for v in setup["outputs"].values())
    cont = _med(rows, "native", "container_sim")
    raw_c = _med(rows, "native", "floor_raw") / cont
    return [
        f"## Fixed 20 ms, {nf:,} steps: the master, the fmucontainer route, libcosim", "",
        *table(rows, [
            ("`emc-cosim run … --set timing.kind=fixed --set timing.step=0.02`: its loop, µs per step",
             "fixed_loop", 1e6, ".1f"),
            ("the same, the whole command, wall time, s", "fixed_command", 1, ".2f"),
            ("fmucontainer: `fmpy.simulate_fmu` of the container (setupExperiment to terminate, fmpy"
             f" recording the same {n_out} outputs), µs per step", "container_sim", 1e6, ".1f"),
            ("fmucontainer: read, extract, instantiate, simulate, free, s", "container_whole", 1, ".2f"),
            ("fmucontainer: its child process (Python start-up and imports too), s", "container_process", 1, ".2f"),
            ("master loop / fmucontainer", "container_ratio", 1, ".2f"),
            (f"libcosim: `simulate_until` (a time-series observer on the same {n_out} outputs), µs per step",
             "libcosim_sim", 1e6, ".1f"),
            ("libcosim: its child process, s", "libcosim_process", 1, ".2f"),
            ("master loop / libcosim", "libcosim_ratio", 1, ".2f")]), "",
        "**fmucontainer** (fmu_manipulation_toolbox's `AssemblyNode`): the two FMUs of each kind as they"
        " are; links motor.omega_meas → ctrl.y, ctrl.u → motor.V; ctrl.r a container input given 6.0 as"
        f" a start value (no reference step: fmpy applies no input signal); the {n_out} recorded outputs"
        " exposed; `sequential=True` (each FMU steps on the outputs just computed: Gauss-Seidel like our"
        " master; the default is parallel, Jacobi); internal step 20 ms. Built in"
        f" {setup['build_s']['python']:.1f} s (pythonfmu) and {setup['build_s']['native']:.1f} s (native);"
        " both kinds run (the pythonfmu kind in fmpy's own Python). Its outputs agree with the master's"
        f" fixed-step run over t < 5 s to {agree:.1e} (not bit for bit: it adds up its own time)."
        " **It cannot take irregular steps**: it declares canHandleVariableCommunicationStepSize, yet"
        " (native kind) five doStep(h = 13 ms) returned fmi2OK while the embedded controller's `interval` stayed"
        f" {sorted({round(p[0], 9) for p in probe})} s and motor.omega moved in {moved} of the 4 later"
        " calls: the embedded FMUs only take whole 20 ms steps.", "",
        "**libcosim** (`libcosimpy`): `CosimExecution.from_step_size(20 ms)`, two local slaves, the same two"
        " connections, ctrl.r initial value 6.0, log level ERROR (the default, debug, logs every FMI call)."
        " Fixed step only, and its algorithm steps the FMUs in parallel on the previous step's values"
        f" (Jacobi): motor.omega at t = 20 ms is {_med(rows, 'native', 'libcosim_omega'):.4g} there, against"
        f" {_med(rows, 'native', 'gs_omega'):.4g} in our run (the motor gets each command a step late).", "",
        "For scale, native FMUs (medians): the floor with prototype-less calls, measured on the uniform"
        f" run above, is {raw_c:.2f}× the fmucontainer route's µs per step (the fmpy-prototype floor"
        f" {_med(rows, 'native', 'floor') / cont:.2f}×): to stay ≤ 0.8× that route, a master making these six"
        f" calls from Python has {(0.8 * cont - _med(rows, 'native', 'floor_raw')) * 1e6:.1f} µs per step"
        " for all its own work.",
    ]


DEFAULTS = {"repeat": 7, "duration": 420.0, "pairs_duration": 200.0, "memory_steps": 10_000_000}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    for key, value in DEFAULTS.items():
        ap.add_argument(f"--{key.replace('_', '-')}", type=type(value), default=value)
    ap.add_argument("--no-write", action="store_true", help="print only, do not write bench/results.md")
    args = ap.parse_args()
    start = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="bench_step_"))
    try:
        rows, setup = measure(args, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    text = report(rows, setup, args, (time.perf_counter() - start) / 60)
    print(text)
    if not args.no_write:
        (HERE / "results.md").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
