"""The measurements of bench/step_cost.py made in child processes:

* the two other co-simulation routes, each in a child process of its own (``python
  bench/step_cost_children.py container|libcosim ARGS...`` prints one JSON line): fmucontainer,
  fmu_manipulation_toolbox's container FMU of EMCController + DCMotor (:func:`build_container`,
  run in the parent) simulated by ``fmpy.simulate_fmu``; libcosim (libcosimpy), the two FMUs
  connected in an execution with a fixed step;
* the peak memory of an `emc-cosim run` and of its CSV writer process (:func:`peak_memory`);
* the floor's six FMI calls made from C (:func:`c_loop`, ``bench/c_step_loop.c``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

STEP = 0.02
FMUS = (("ctrl", "EMCController"), ("motor", "DCMotor"))


# ------------------------------------------------------------------ the same calls from C
def c_loop(fmu_dir: Path, times: np.ndarray, outputs: dict, work: Path) -> float:
    """Seconds per step of bench/c_step_loop.c (the floor's six calls, from C; best of its 5
    passes) on the FMUs of ``fmu_dir``: what the native FMUs themselves cost."""
    import zipfile

    from fmpy import read_model_description

    from cosim.fmu import FMUFile
    from emc_fmu.statusshim import SHIM_DIR

    exe = work / "c_step_loop"
    if not exe.exists():
        subprocess.run(["gcc", "-O2", f"-I{SHIM_DIR / 'include'}", "-o", str(exe),
                        str(Path(__file__).with_name("c_step_loop.c")), "-ldl"], check=True)
    args = []
    for inst, name in FMUS:
        d = work / f"c_{name}"
        if not d.exists():
            with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as z:
                z.extractall(d)
        args += [str(d), read_model_description(str(fmu_dir / f"{name}.fmu")).guid]
    (work / "times.bin").write_bytes(times.astype("<f8").tobytes())
    with FMUFile(fmu_dir / "EMCController.fmu") as cf, FMUFile(fmu_dir / "DCMotor.fmu") as mf:
        cv, mv = cf.variables, mf.variables
        vrs = lambda v, names: ",".join(str(v[n].value_reference) for n in names)  # noqa: E731
        args += [str(work / "times.bin"), str(cv["y"].value_reference), str(cv["r"].value_reference),
                 vrs(cv, outputs["ctrl"]), vrs(mv, outputs["motor"]), str(outputs["ctrl"].index("u")),
                 str(outputs["motor"].index("omega_meas")), str(mv["V"].value_reference), "5"]
    run = subprocess.run([str(exe), *args], check=True, capture_output=True, text=True)
    return float(run.stdout.strip()) * 1e-9


# ------------------------------------------------------------------ fmucontainer
def build_container(fmu_dir: Path, where: Path, outputs: dict) -> tuple[Path, float]:
    """pair.fmu: EMCController then DCMotor, sequential (Gauss-Seidel), internal step 20 ms."""
    import logging

    from fmu_manipulation_toolbox.assembly import AssemblyNode

    logging.getLogger("fmu_manipulation_toolbox").setLevel(logging.CRITICAL)
    where.mkdir(parents=True)
    for _, name in FMUS:
        shutil.copy(fmu_dir / f"{name}.fmu", where)
    start = time.perf_counter()
    node = AssemblyNode("pair.fmu", step_size=STEP, sequential=True, auto_link=False,
                        auto_input=False, auto_output=False)
    for _, name in FMUS:
        node.add_fmu(f"{name}.fmu")
    node.add_link("DCMotor.fmu", "omega_meas", "EMCController.fmu", "y")
    node.add_link("EMCController.fmu", "u", "DCMotor.fmu", "V")
    node.add_input("r", "EMCController.fmu", "r")
    for inst, name in FMUS:
        for n in outputs[inst]:
            node.add_output(f"{name}.fmu", n, f"{inst}.{n}")
    node.add_output("EMCController.fmu", "interval", "ctrl.interval")     # for the probe only
    node.make_fmu(where)
    return where / "pair.fmu", time.perf_counter() - start


def child_container(path: str, duration: str, outs: str, out: str) -> dict:
    """fmpy.simulate_fmu of the container, then five doSteps of 13 ms on a new instance."""
    from fmpy import extract, instantiate_fmu, read_model_description, simulate_fmu

    t0 = time.perf_counter()
    md = read_model_description(path, validate=False)
    unzip = extract(path)
    fmu = instantiate_fmu(unzip, md)
    t1 = time.perf_counter()
    res = simulate_fmu(unzip, model_description=md, fmu_instance=fmu, stop_time=float(duration),
                       output_interval=STEP, output=json.loads(outs), start_values={"r": 6.0},
                       validate=False)
    t2 = time.perf_counter()
    fmu.freeInstance()
    t3 = time.perf_counter()
    np.save(out, res)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = instantiate_fmu(unzip, md)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr["r"]], [6.0])
    fmu.exitInitializationMode()
    probe = []
    for k in range(5):                      # fmpy raises on a status worse than fmi2Warning
        fmu.doStep(k * 0.013, 0.013)
        probe.append(fmu.getReal([vr["ctrl.interval"], vr["motor.omega"]]))
    fmu.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    return {"sim": (t2 - t1) / (len(res) - 1), "whole": t3 - t0, "probe": probe}


def agreement(res_npy: Path, col: dict, until: float = 5.0) -> float:
    """Largest difference between the container's outputs and the master's (fixed 20 ms) over
    t < ``until`` (both have r = 6 there). At t_k+1 the container gives the controller outputs
    the master records at t_k (computed there, held), and the plant's of t_k+1."""
    res = np.load(res_npy)
    n = int(np.sum(col["time"] < until))
    worst = 0.0
    for name in res.dtype.names[1:]:
        ours = col[name][:n] if name.startswith("ctrl.") else col[name][1:n + 1]
        worst = max(worst, float(np.max(np.abs(res[name][1:n + 1] - ours))))
    return worst


# ------------------------------------------------------------------ libcosim
def child_libcosim(fmu_dir: str, duration: str, outs: str) -> dict:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)          # its default (debug) logs every FMI call
    outputs, n_steps, end = json.loads(outs), round(float(duration) / STEP), round(float(duration) * 1e9)
    t0 = time.perf_counter()
    ex = CosimExecution.from_step_size(step_size=round(STEP * 1e9))
    idx = {i: ex.add_local_slave(CosimLocalSlave(fmu_path=str(Path(fmu_dir, f"{n}.fmu")), instance_name=i))
           for i, n in FMUS}
    vr = {i: {v.name.decode(): v.reference for v in ex.slave_variables(s)} for i, s in idx.items()}
    c, m = idx["ctrl"], idx["motor"]
    ok = [ex.connect_real_variables(m, vr["motor"]["omega_meas"], c, vr["ctrl"]["y"]) == 0,
          ex.connect_real_variables(c, vr["ctrl"]["u"], m, vr["motor"]["V"]) == 0,
          ex.real_initial_value(c, vr["ctrl"]["r"], 6.0)]
    obs = CosimObserver.create_time_series(buffer_size=n_steps + 8)    # records what we record
    ok.append(ex.add_observer(obs))
    ok += [obs.start_time_series(idx[i], vr[i][n], CosimVariableType.REAL) for i, _ in FMUS for n in outputs[i]]
    t1 = time.perf_counter()
    ok.append(ex.simulate_until(target_time=end))
    t2 = time.perf_counter()
    omega = obs.time_series_real_samples(m, vr["motor"]["omega"], from_step=0, sample_count=3)[2]
    if not all(ok) or ex.status().current_time != end:
        raise RuntimeError(f"libcosim: {ok}, stopped at {ex.status().current_time} ns")
    return {"sim": (t2 - t1) / n_steps, "whole": t2 - t0, "omega": omega}


# ------------------------------------------------------------------ memory
def _tree_rss(pid: int) -> dict[int, tuple[int, int]]:
    """(VmRSS, VmHWM) in kB of ``pid`` and of its children (Linux /proc)."""
    out = {}
    try:
        pids = [pid] + [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
        for p in pids:
            status = dict(line.split(":", 1) for line in Path(f"/proc/{p}/status").read_text().splitlines())
            out[p] = (int(status["VmRSS"].split()[0]), int(status["VmHWM"].split()[0]))
    except (OSError, KeyError, ValueError):      # a process ended between two reads
        pass
    return out


def peak_memory(cmd: list[str], out: Path) -> dict:
    """Peak RSS of the `emc-cosim run` command ``cmd`` (writing into ``out``) and of its CSV
    writer child: their VmHWM polled every 0.2 s, the largest sampled sum of their VmRSS, and
    ru_maxrss from wait4 (the larger of the two processes' peaks: the master reaps its writer)."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    hwm: dict[int, int] = {}
    peak_sum = 0
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        sample = _tree_rss(proc.pid)
        peak_sum = max(peak_sum, sum(rss for rss, _ in sample.values()))
        for p, (_, high) in sample.items():
            hwm[p] = max(hwm.get(p, 0), high)
        time.sleep(0.2)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - start
    m = json.loads((out / "metrics.json").read_text())
    size = (out / "results.csv").stat().st_size
    shutil.rmtree(out, ignore_errors=True)
    if proc.returncode or m["status"] != "ok":
        raise RuntimeError(f"memory run: exit status {proc.returncode}, {m.get('error')}")
    writer = max((v for p, v in hwm.items() if p != proc.pid), default=0)
    return {"steps": m["n_steps"], "wall": wall, "loop": m["loop_wall_s"], "csv_gb": size / 1e9,
            "master_mb": hwm.get(proc.pid, 0) / 1024, "writer_mb": writer / 1024, "sum_mb": peak_sum / 1024,
            "rusage_mb": usage.ru_maxrss / 1024,
            "bound_mb": (hwm.get(proc.pid, 0) + max(writer, usage.ru_maxrss)) / 1024}


if __name__ == "__main__":
    route = {"container": child_container, "libcosim": child_libcosim}[sys.argv[1]]
    print(json.dumps(route(*sys.argv[2:])))
