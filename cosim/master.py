"""The co-simulation master: steps FMUs at irregular communication intervals with a network
model between them (DESIGN.md §6).

Communication points t_k come from the timing model. At each t_k:

* **Gauss-Seidel** (default): the controllers step first, from the plants' outputs at t_k
  (through the sensor links), then the plants step over [t_k, t_{k+1}] with the commands just
  computed (through the actuator links). This is exactly a digital controller with zero
  computation time sampling at t_k: no artificial delay. It is the default because the
  controllers are sample-and-hold FMUs whose output for [t_k, t_{k+1}) depends on the inputs
  at t_k, and the plants have no direct feed-through, so the sequence is well defined.
* **Jacobi**: every FMU steps from the outputs available at t_k; the plants then use the
  commands of t_{k-1}, one interval of delay (a numerical artefact, or a model of a
  one-sample computation delay).

Network (``cosim.network``): a lost measurement reaches the controller as ``valid = false``
with its value input holding the last delivery; a lost command leaves the actuator holding its
last one; a delayed command arriving inside an interval is a communication point inserted for
that plant alone (its ``substep_flag`` input, e.g. DCMotor's ``sample``, is false on the
inserted sub-step so the encoder reads over the whole sampling interval).

Results are streamed to ``results.csv`` (one row per communication point, values at t_k:
controller outputs computed at t_k, plant outputs at t_k, inputs held over [t_k, t_{k+1})),
metrics to ``metrics.json``. A failure stops the run with everything before it on disk.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .fmu import FMUError, FMUFile, FMULoadError, Slave
from .metrics import MetricsAccumulator
from .network import Link, has_delay
from .paths import default_fmu_dir, ensure_built
from .recorder import Recorder, write_json
from .reference import make_signal
from .scenario import Scenario, ScenarioError
from .timing import FixedTiming, ReplayTiming, TimingError, UniformTiming

BUNDLED_FMUS = ("EMCController", "PIController", "DCMotor", "DiffDriveRobot")
MIN_SUBSTEP_S = 1e-9


class RunError(RuntimeError):
    """The run stopped: ``where`` says at which time, the results before it are on disk."""


class NonFiniteOutput(FMUError):
    pass


@dataclass
class RunResult:
    status: str                    # ok | failed | timeout | interrupted
    out_dir: Path
    metrics: dict
    error: str | None = None
    rebuilt: list = field(default_factory=list)


def make_timing(scenario: Scenario, seed: np.random.SeedSequence):
    t = scenario.timing
    if t.kind == "fixed":
        return FixedTiming(t.step)
    if t.kind == "uniform":
        return UniformTiming(t.min, t.max, seed=seed)
    return ReplayTiming(str(t.file), t.column)


# ------------------------------------------------------------------------- the system
class _Port:
    """One instance's variables the master sets or reads, with their value references."""

    def __init__(self, slave: Slave, names: list[str]):
        self.names = names
        fmu = slave.fmu
        self.by_type: dict[str, tuple[list[int], list[int]]] = {}
        for i, n in enumerate(names):
            v = fmu.variables[n]
            vrs, pos = self.by_type.setdefault(v.type, ([], []))
            vrs.append(v.value_reference)
            pos.append(i)


class System:
    """The scenario's FMUs loaded, checked against their model descriptions, instantiated."""

    def __init__(self, scenario: Scenario, fmu_dir: Path | None = None, *, fmu_loader=None,
                 build: bool = True):
        """``fmu_loader(path) -> FMUFile`` supplies (cached) FMU files that this system then
        neither extracts nor deletes (sweeps load each FMU once per worker process);
        ``build = False`` never (re)builds the bundled FMUs."""
        self.scenario = scenario
        self.fmu_dir = Path(fmu_dir) if fmu_dir else default_fmu_dir()
        self.fmu_loader = fmu_loader
        self.build = build
        self.rebuilt: list[str] = []
        self.files: dict[str, FMUFile] = {}
        self.slaves: dict[str, Slave] = {}
        try:
            self._load()
            self._check()
        except BaseException:
            self.close()
            raise

    def _fmu_path(self, spec) -> Path:
        if spec.fmu in BUNDLED_FMUS:
            return self.fmu_dir / f"{spec.fmu}.fmu"
        return Path(spec.fmu)

    def _load(self) -> None:
        bundled = sorted({i.fmu for i in self.scenario.instances if i.fmu in BUNDLED_FMUS})
        if bundled and self.build:
            self.rebuilt = ensure_built(self.fmu_dir, bundled)
        self.file_of: dict[str, FMUFile] = {}
        for spec in self.scenario.instances:
            path = self._fmu_path(spec)
            key = str(path.resolve())
            if key not in self.files:
                try:
                    self.files[key] = (self.fmu_loader or FMUFile)(path)
                except FMULoadError as exc:
                    raise ScenarioError(self.scenario.file, f"instances.{spec.name}.fmu", str(exc)) from None
            self.file_of[spec.name] = self.files[key]

    def variable(self, ref: str):
        inst, name = ref.split(".", 1)
        return self.file_of[inst].variables.get(name)

    def _check(self) -> None:
        sc = self.scenario
        err = lambda key, msg: ScenarioError(sc.file, key, msg)  # noqa: E731
        for spec in sc.instances:
            f = self.file_of[spec.name]
            for p, value in spec.parameters.items():
                v = f.variables.get(p)
                key = f"instances.{spec.name}.parameters.{p}"
                if v is None:
                    raise err(key, f"{f.path.name} has no variable {p!r}")
                if v.causality != "parameter":
                    raise err(key, f"{p!r} is an {v.causality}, not a parameter")
                if v.type == "Boolean" and not isinstance(value, bool):
                    raise err(key, f"{p!r} is Boolean: expected true or false, got {value!r}")
                if v.type == "Integer" and (isinstance(value, bool) or not isinstance(value, int)):
                    raise err(key, f"{p!r} is Integer: expected an integer, got {value!r}")
                if v.type == "Real" and isinstance(value, bool):
                    raise err(key, f"{p!r} is Real: expected a number, got {value!r}")
            if spec.substep_flag:
                v = f.variables.get(spec.substep_flag)
                if v is None or v.causality != "input" or v.type != "Boolean":
                    raise err(f"instances.{spec.name}.substep_flag",
                              f"{spec.substep_flag!r}: expected a Boolean input of {f.path.name}")
        for k, c in enumerate(sc.connections):
            src, dst = self.variable(c.src), self.variable(c.dst)
            key = f"connections[{k}]"
            if src is None:
                raise err(key + ".from", f"{c.src}: no such variable in {self._file_name(c.src)}")
            if dst is None:
                raise err(key + ".to", f"{c.dst}: no such variable in {self._file_name(c.dst)}")
            if src.causality != "output":
                raise err(key + ".from", f"{c.src} is an {src.causality}, expected an output")
            if dst.causality != "input":
                raise err(key + ".to", f"{c.dst} is an {dst.causality}, expected an input")
            if src.type != dst.type:
                raise err(key, f"type mismatch: {c.src} is {src.type}, {c.dst} is {dst.type}")
            if c.valid:
                v = self.variable(c.valid)
                if v is None or v.causality != "input" or v.type != "Boolean":
                    raise err(key + ".valid", f"{c.valid}: expected a Boolean input")
            if c.link == "actuator" and c.src.split(".")[0] == c.dst.split(".")[0]:
                raise err(key, "an actuator link must join two instances")
        for k, s in enumerate(sc.signals):
            for target in s.targets:
                v = self.variable(target)
                if v is None or v.causality != "input" or v.type != "Real":
                    raise err(f"signals[{k}].to", f"{target}: expected a Real input")
        refs = [("output.record", r) for r in sc.record] + [("output.xy", r) for r in sc.plots["xy"]]
        m = sc.metrics
        refs += [("metrics.tracking", r) for pair in m.tracking for r in pair]
        refs += [("metrics.model_error", r) for r in m.model_error]
        refs += [("metrics.command", r) for r in m.command]
        for key, r in refs:
            if self.variable(r) is None:
                raise err(key, f"{r}: no such variable in {self._file_name(r)}")

    def _file_name(self, ref: str) -> str:
        return self.file_of[ref.split(".", 1)[0]].path.name

    def instantiate(self, start_time: float) -> None:
        for spec in self.scenario.instances:
            slave = Slave(self.file_of[spec.name], spec.name)
            self.slaves[spec.name] = slave
            slave.setup(start_time)
            slave.enter_initialization()
            if spec.parameters:
                slave.set(dict(spec.parameters))
            slave.exit_initialization()

    def close(self) -> None:
        for slave in self.slaves.values():
            try:
                slave.free()
            except FMUError:
                pass
        self.slaves.clear()
        if self.fmu_loader is None:
            for f in self.files.values():
                f.close()
        self.files.clear()


# ------------------------------------------------------------------------- the run
class _Instance:
    """Per-instance bookkeeping for the loop: what to set and read, and the command queue."""

    def __init__(self, spec, slave: Slave):
        self.spec, self.slave, self.name = spec, slave, spec.name
        self.controller = spec.role == "controller"
        self.inputs: list[str] = []          # set each step (connections, signals, valid flags)
        self.outputs: list[str] = []         # read after each step
        self.actuated: list[str] = []        # inputs fed by actuator links
        self.queue: list = []                # (arrival time, seq, input name, value, send time)
        self.last_send: dict[str, float] = {}
        self.sensor_delay = 0.0


class Master:
    """Runs one scenario. ``run()`` writes the results and returns a :class:`RunResult`."""

    def __init__(self, scenario: Scenario, out_dir: Path, *, fmu_dir: Path | None = None,
                 plots: bool | None = None, max_wall_time: float | None = None,
                 flush_every: int = 200, fmu_loader=None, build: bool = True):
        self.scenario = scenario
        self.fmu_loader, self.build = fmu_loader, build
        self.out_dir = Path(out_dir)
        self.fmu_dir = fmu_dir
        self.plots = scenario.plots["enabled"] if plots is None else plots
        self.max_wall_time = max_wall_time
        self.flush_every = flush_every

    # .................................................................. set-up
    def _times(self, seed) -> np.ndarray:
        try:
            return make_timing(self.scenario, seed).points(self.scenario.duration)
        except TimingError as exc:
            raise ScenarioError(self.scenario.file, "timing", str(exc)) from None

    def _build_loop(self, system: System):
        sc = self.scenario
        seeds = np.random.SeedSequence(sc.seed).spawn(2 + len(sc.connections))
        self.times = self._times(seeds[0])
        insts = {s.name: _Instance(s, None) for s in sc.instances}
        self.insts = insts
        self.links: list[tuple] = []              # (connection, Link)
        for k, c in enumerate(sc.connections):
            dst_inst, dst_var = c.dst.split(".", 1)
            src_inst, src_var = c.src.split(".", 1)
            insts[src_inst].outputs.append(src_var)
            link = Link(sc.network[c.link], seeds[2 + k]) if c.link else None
            if c.link == "actuator":
                insts[dst_inst].actuated.append(dst_var)
            else:
                insts[dst_inst].inputs.append(dst_var)
            if c.valid:
                v_inst, v_var = c.valid.split(".", 1)
                insts[v_inst].inputs.append(v_var)
            self.links.append((c, link))
        self.signals = [(make_signal(s), s.targets) for s in sc.signals]
        for s in sc.signals:
            for target in s.targets:
                i, v = target.split(".", 1)
                insts[i].inputs.append(v)
        extra = list(sc.record) + [r for pair in sc.metrics.tracking for r in pair] \
            + list(sc.metrics.model_error) + list(sc.metrics.command) + list(sc.plots["xy"])
        for ref in extra:
            i, v = ref.split(".", 1)
            var = system.variable(ref)
            if var.causality == "output" and v not in insts[i].outputs:
                insts[i].outputs.append(v)
        for inst in insts.values():
            inst.outputs = list(dict.fromkeys(inst.outputs))
            inst.inputs = list(dict.fromkeys(inst.inputs))
            if inst.spec.substep_flag and inst.spec.substep_flag in inst.inputs:
                raise ScenarioError(sc.file, f"instances.{inst.name}.substep_flag",
                                    "the flag input is already driven by a connection or signal")
        # columns: time, interval, every output read, every input set, network flags
        cols = ["time", "interval"]
        for inst in insts.values():
            cols += [f"{inst.name}.{v}" for v in inst.outputs]
        for inst in insts.values():
            cols += [f"{inst.name}.{v}" for v in inst.inputs + inst.actuated]
        for ref in extra:
            if ref not in cols:
                cols.append(ref)                  # parameters or locals asked for
        self.flag_of_error: dict[str, str] = {}
        for c, link in self.links:
            if link is not None:
                cols.append(f"{c.dst}.lost")
                if c.link == "actuator" or has_delay(link.spec):
                    cols.append(f"{c.dst}.delay")
        for c, link in self.links:
            if c.link == "sensor" and link is not None:
                ctrl = c.dst.split(".", 1)[0]
                for e in sc.metrics.model_error:
                    if e.split(".", 1)[0] == ctrl:
                        self.flag_of_error[e] = f"{c.dst}.lost"
        self.columns = list(dict.fromkeys(cols))
        self.col_index = {c: i for i, c in enumerate(self.columns)}
        self.n_lost = {"sensor": 0, "actuator": 0}

    # .................................................................. helpers
    def _read(self, inst: _Instance, t: float, values: dict) -> None:
        slave = inst.slave
        for typ, (vrs, _) in inst.read_port.by_type.items():
            got = {"Real": slave.get_real, "Integer": slave.get_integer,
                   "Boolean": slave.get_boolean}[typ](vrs)
            for n, x in zip(inst.read_names[typ], got):
                if typ == "Real" and not math.isfinite(x):
                    raise NonFiniteOutput(inst.name, f"output {n} = {x!r}", t, None,
                                          detail="a non-finite value")
                values[f"{inst.name}.{n}"] = x

    def _write_inputs(self, inst: _Instance, values: dict) -> None:
        slave = inst.slave
        for typ, (vrs, pos) in inst.write_port.by_type.items():
            vals = [values[inst.write_keys[p]] for p in pos]
            {"Real": slave.set_real, "Integer": slave.set_integer,
             "Boolean": slave.set_boolean}[typ](vrs, vals)

    def _apply_arrivals(self, inst: _Instance, until: float, values: dict, row: dict) -> None:
        q = inst.queue
        changed = {}
        while q and q[0][0] <= until:
            _, _, var, value, sent = heapq.heappop(q)
            if sent >= inst.last_send.get(var, -math.inf):    # never apply an older command
                inst.last_send[var] = sent
                changed[var] = value
        if changed:
            names = list(changed)
            inst.slave.set({n: changed[n] for n in names})
            for n in names:
                values[f"{inst.name}.{n}"] = changed[n]

    def _step_plant(self, inst: _Instance, t: float, h: float, values: dict, row: dict) -> None:
        end = t + h
        self._apply_arrivals(inst, t + MIN_SUBSTEP_S, values, row)
        for var in inst.actuated:                       # the command held at t_k
            row[f"{inst.name}.{var}"] = values.get(f"{inst.name}.{var}", 0.0)
        flag = inst.spec.substep_flag
        t_cur = t
        while inst.queue and inst.queue[0][0] < end - MIN_SUBSTEP_S:
            arrival = inst.queue[0][0]
            if arrival - t_cur >= MIN_SUBSTEP_S:
                if flag:
                    inst.slave.set({flag: False})
                inst.slave.do_step(t_cur, arrival - t_cur)
                t_cur = arrival
            self._apply_arrivals(inst, arrival, values, row)
        if flag and t_cur > t:
            inst.slave.set({flag: True})
        inst.slave.do_step(t_cur, end - t_cur)

    def _send_commands(self, ctrl: _Instance, t: float, values: dict, row: dict) -> None:
        for c, link in self.links:
            if c.link != "actuator" or c.src.split(".", 1)[0] != ctrl.name:
                continue
            dst_name, dst_var = c.dst.split(".", 1)
            dst = self.insts[dst_name]
            lost = link.loss.lost(t)
            row[f"{c.dst}.lost"] = lost
            if lost:
                self.n_lost["actuator"] += 1
                row[f"{c.dst}.delay"] = 0.0
                continue
            delay = ctrl.sensor_delay + link.delay()
            row[f"{c.dst}.delay"] = delay
            self._seq += 1
            heapq.heappush(dst.queue, (t + delay, self._seq, dst_var, values[c.src], t))

    def _sense(self, inst: _Instance, t: float, values: dict, row: dict) -> None:
        """Deliver connection values and signals to ``inst`` for the step at t."""
        inst.sensor_delay = 0.0
        for c, link in self.links:
            if c.dst.split(".", 1)[0] != inst.name or c.link == "actuator":
                continue
            if link is None:
                values[c.dst] = values[c.src]
                continue
            lost = link.loss.lost(t)
            row[f"{c.dst}.lost"] = lost
            if lost:
                self.n_lost["sensor"] += 1
            else:
                values[c.dst] = values[c.src]
                if has_delay(link.spec):
                    d = link.delay()
                    row[f"{c.dst}.delay"] = d
                    inst.sensor_delay = max(inst.sensor_delay, d)
            if c.valid:
                values[c.valid] = not lost

    # .................................................................. run
    def run(self) -> RunResult:
        sc = self.scenario
        self.out_dir.mkdir(parents=True, exist_ok=True)
        for stale in ("results.csv", "metrics.json"):
            (self.out_dir / stale).unlink(missing_ok=True)
        write_json(self.out_dir / "scenario.json", {"file": str(sc.file), **sc.raw})
        wall0 = time.perf_counter()
        system = System(sc, self.fmu_dir, fmu_loader=self.fmu_loader, build=self.build)
        status, error, where = "ok", None, None
        recorder = metrics = None
        try:
            self._build_loop(system)
            t0 = float(self.times[0])
            system.instantiate(t0)
            for inst in self.insts.values():
                inst.slave = system.slaves[inst.name]
                inst.read_names = {}
                inst.read_port = _Port(inst.slave, inst.outputs)
                for typ, (_, pos) in inst.read_port.by_type.items():
                    inst.read_names[typ] = [inst.outputs[p] for p in pos]
                inst.write_keys = [f"{inst.name}.{v}" for v in inst.inputs]
                inst.write_port = _Port(inst.slave, inst.inputs)
            recorder = Recorder(self.out_dir / "results.csv", self.columns, flush_every=self.flush_every)
            metrics = MetricsAccumulator(self.columns, sc.metrics, valid_flag_of=self.flag_of_error)
            where = self._loop(system, recorder, metrics, wall0)
        except FMUError as exc:
            status, error = "failed", str(exc)
            where = exc.time
        except _Timeout as exc:
            status, error, where = "timeout", str(exc), exc.time
        except KeyboardInterrupt:
            status, error, where = "interrupted", "interrupted (Ctrl-C)", getattr(self, "_t", None)
        finally:
            if recorder is not None:
                recorder.close()
            system.close()
        result = metrics.result() if metrics is not None else {}
        result.update({
            "n_lost": sum(self.n_lost.values()) if hasattr(self, "n_lost") else 0,
            "n_lost_sensor": self.n_lost["sensor"] if hasattr(self, "n_lost") else 0,
            "n_lost_actuator": self.n_lost["actuator"] if hasattr(self, "n_lost") else 0,
            "wall_time_s": time.perf_counter() - wall0,
            "status": status,
            "scenario": sc.name,
            "seed": sc.seed,
        })
        if error:
            result["error"] = error
            result["stopped_at_s"] = where
        write_json(self.out_dir / "metrics.json", result)
        if self.plots and recorder is not None and recorder.n_rows > 1:
            from .plots import plot_run
            plot_run(self.out_dir, sc, self.columns)
        return RunResult(status, self.out_dir, result, error, system.rebuilt)

    def _loop(self, system: System, recorder: Recorder, metrics: MetricsAccumulator, wall0: float):
        times = self.times
        insts = list(self.insts.values())
        controllers = [i for i in insts if i.controller]
        plants = [i for i in insts if not i.controller]
        jacobi = self.scenario.ordering == "jacobi"
        values: dict = {}
        for inst in insts:
            self._read(inst, float(times[0]), values)
            for key in inst.write_keys + [f"{inst.name}.{v}" for v in inst.actuated]:
                var = system.variable(key)
                default = {"Boolean": False, "Integer": 0}.get(var.type, 0.0)
                values.setdefault(key, default if var.start is None else var.start)
        self._seq = 0
        columns = self.columns
        limit = self.max_wall_time
        for k in range(len(times) - 1):
            t = float(times[k])
            h = float(times[k + 1]) - t
            self._t = t
            row = {"time": t, "interval": h}
            for fn, targets in self.signals:          # reference signals, sampled at t_k
                for target, value in zip(targets, fn(t)):
                    values[target] = value
            for p in plants:                          # plant outputs at t_k
                for v in p.outputs:
                    key = f"{p.name}.{v}"
                    row[key] = values[key]
            if jacobi:
                snapshot = dict(values)
                for inst in insts:
                    self._sense(inst, t, snapshot, row)
                    for key in inst.write_keys:
                        values[key] = snapshot[key]
                for ctrl in controllers:              # commands of t_{k-1} go out now
                    self._send_commands(ctrl, t, snapshot, row)
                for inst in insts:
                    self._write_inputs(inst, values)
                    if inst.actuated:
                        self._step_plant(inst, t, h, values, row)
                    else:
                        inst.slave.do_step(t, h)
                for inst in insts:
                    self._read(inst, t + h, values)
            else:
                for ctrl in controllers:
                    self._sense(ctrl, t, values, row)
                    self._write_inputs(ctrl, values)
                    ctrl.slave.do_step(t, h)
                    self._read(ctrl, t + h, values)
                    self._send_commands(ctrl, t, values, row)
                for p in plants:
                    self._sense(p, t, values, row)
                    self._write_inputs(p, values)
                    if p.actuated:
                        self._step_plant(p, t, h, values, row)
                    else:
                        p.slave.do_step(t, h)
                    self._read(p, t + h, values)
            for ctrl in controllers:                  # controller outputs computed at t_k
                for v in ctrl.outputs:
                    key = f"{ctrl.name}.{v}"
                    row[key] = values[key]
            for inst in insts:
                for key in inst.write_keys:
                    row.setdefault(key, values[key])
            out = [row.get(c, 0.0) for c in columns]
            recorder.add(out)
            metrics.add(out)
            if limit is not None and time.perf_counter() - wall0 > limit:
                raise _Timeout(f"wall-clock limit of {limit:g} s reached at t = {t + h:.6g} s", t + h)
        return float(times[-1])


class _Timeout(Exception):
    def __init__(self, message: str, t: float):
        super().__init__(message)
        self.time = t


def run_scenario(scenario: Scenario, out_dir: Path, **kwargs) -> RunResult:
    return Master(scenario, out_dir, **kwargs).run()
