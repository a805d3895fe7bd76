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
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fmpy.fmi1 import FMICallException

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
class System:
    """The scenario's FMUs loaded, checked against their model descriptions, instantiated."""

    def __init__(self, scenario: Scenario, fmu_dir: Path | None = None, *, fmu_loader=None,
                 build: bool = True):
        """``fmu_loader(path) -> FMUFile`` supplies (cached) FMU files that this system then
        neither extracts nor deletes (sweeps load each FMU once per worker process);
        ``build = False`` never (re)builds the bundled FMUs."""
        self.scenario = scenario
        self.fmu_dir = Path(fmu_dir) if fmu_dir else default_fmu_dir(scenario.fmu_kind)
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
            self.rebuilt = ensure_built(self.fmu_dir, bundled, kind=self.scenario.fmu_kind)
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
    """Per-instance plan of the loop, compiled once: value slots to write and read per FMI type,
    the sensor links feeding it, its command queue (actuator links)."""

    def __init__(self, spec, slave: Slave | None):
        self.spec, self.slave, self.name = spec, slave, spec.name
        self.controller = spec.role == "controller"
        self.inputs: list[str] = []          # set each step (connections, signals, valid flags)
        self.outputs: list[str] = []         # read after each step (outputs and any recorded variable)
        self.actuated: list[str] = []        # inputs fed by actuator links
        self.queue: list = []                # (arrival time, seq, slot, value, send time, vr, type)
        self.last_send: dict[int, float] = {}
        self.sensor_delay = 0.0


class _Link:
    """A compiled connection: value slots of both ends and the network process."""

    __slots__ = ("conn", "link", "src", "dst", "valid", "lost", "delay", "kind", "dst_inst",
                 "src_inst", "vr", "type", "lossy", "delayed", "direct")

    def __init__(self, conn, link, slot, system):
        self.conn, self.link, self.kind = conn, link, conn.link
        self.src, self.dst = slot[conn.src], slot[conn.dst]
        self.src_inst = conn.src.split(".", 1)[0]
        self.dst_inst = conn.dst.split(".", 1)[0]
        self.valid = slot[conn.valid] if conn.valid else None
        self.lost = slot.get(f"{conn.dst}.lost")
        self.delay = slot.get(f"{conn.dst}.delay")
        var = system.variable(conn.dst)
        self.vr, self.type = var.value_reference, var.type
        self.lossy = link is not None and (link.spec.loss.kind != "none" or bool(link.spec.loss.outages))
        self.delayed = link is not None and has_delay(link.spec)
        self.direct = False


class Master:
    """Runs one scenario. ``run()`` writes the results and returns a :class:`RunResult`.

    The loop works on one flat list of values (``vals``) with every variable at a fixed slot,
    compiled once from the scenario: per step it only moves floats between slots and makes the
    batched FMI calls (one get/set per FMI type and instance).
    """

    def __init__(self, scenario: Scenario, out_dir: Path, *, fmu_dir: Path | None = None,
                 plots: bool | None = None, max_wall_time: float | None = None,
                 flush_every: int = 500, fmu_loader=None, build: bool = True,
                 max_discard_retries: int = 8, hard_timeout: bool = False, hard_grace_s: float = 2.0):
        """``max_wall_time`` (s) stops the run between two steps once exceeded. With
        ``hard_timeout`` a watchdog also ends the *process* ``hard_grace_s`` later if an FMU
        call never returns (results flushed, metrics.json written, exit status 124): for
        command-line runs, where a hung FMU must not hang the tool."""
        self.scenario = scenario
        self.fmu_loader, self.build = fmu_loader, build
        self.out_dir = Path(out_dir)
        self.fmu_dir = fmu_dir
        self.plots = scenario.plots["enabled"] if plots is None else plots
        self.max_wall_time = max_wall_time
        self.flush_every = flush_every
        self.max_discard_retries = max_discard_retries
        self.n_discard_retries = 0
        self.hard_timeout, self.hard_grace_s = hard_timeout, hard_grace_s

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
        links = []
        for k, c in enumerate(sc.connections):
            dst_inst, dst_var = c.dst.split(".", 1)
            src_inst, src_var = c.src.split(".", 1)
            insts[src_inst].outputs.append(src_var)
            if c.link == "actuator":
                insts[dst_inst].actuated.append(dst_var)
            else:
                insts[dst_inst].inputs.append(dst_var)
            if c.valid:
                v_inst, v_var = c.valid.split(".", 1)
                insts[v_inst].inputs.append(v_var)
            links.append((c, Link(sc.network[c.link], seeds[2 + k]) if c.link else None))
        self.signals_spec = [(make_signal(s), s.targets) for s in sc.signals]
        for s in sc.signals:
            for target in s.targets:
                i, v = target.split(".", 1)
                insts[i].inputs.append(v)
        extra = list(sc.record) + [r for pair in sc.metrics.tracking for r in pair] \
            + list(sc.metrics.model_error) + list(sc.metrics.command) + list(sc.plots["xy"])
        for ref in extra:
            i, v = ref.split(".", 1)
            if system.variable(ref).causality != "input" and v not in insts[i].outputs:
                insts[i].outputs.append(v)
        for inst in insts.values():
            inst.outputs = list(dict.fromkeys(inst.outputs))
            inst.inputs = list(dict.fromkeys(inst.inputs))
            if inst.spec.substep_flag and inst.spec.substep_flag in inst.inputs:
                raise ScenarioError(sc.file, f"instances.{inst.name}.substep_flag",
                                    "the flag input is already driven by a connection or signal")
        controllers = [i for i in insts.values() if i.controller]
        plants = [i for i in insts.values() if not i.controller]
        # Row layout: values at t_k. Plant outputs are taken before the plants step, everything
        # else (controller outputs, inputs, network flags) after the step.
        pre = [f"{p.name}.{v}" for p in plants for v in p.outputs]
        post = [f"{c_.name}.{v}" for c_ in controllers for v in c_.outputs]
        post += [f"{i.name}.{v}" for i in insts.values() for v in i.inputs]
        post += [f"{i.name}.{v}" for i in insts.values() for v in i.actuated]
        flags = []
        for c, link in links:
            if link is not None:
                flags.append(f"{c.dst}.lost")
                if c.link == "actuator" or has_delay(link.spec):
                    flags.append(f"{c.dst}.delay")
        post += flags
        self.columns = ["time", "interval"] + list(dict.fromkeys(pre + post))
        # value slots: every variable the loop touches, then the 'held at t_k' copies of
        # actuated inputs and the network flags (their column names are their keys)
        keys = [f"{i.name}.{v}" for i in insts.values() for v in i.outputs + i.inputs + i.actuated]
        keys += [f"{i.name}.{i.spec.substep_flag}" for i in insts.values() if i.spec.substep_flag]
        keys += [f"held:{i.name}.{v}" for i in insts.values() for v in i.actuated] + flags
        self.slot = slot = {k: n for n, k in enumerate(dict.fromkeys(keys))}
        self.vals = [0.0] * len(slot)
        self.pre_slots = [slot[k] for k in dict.fromkeys(pre)]
        post_keys = [k for k in dict.fromkeys(pre + post) if k not in set(pre)]
        self.post_slots = [slot[f"held:{k}"] if f"held:{k}" in slot else slot[k] for k in post_keys]
        self.links = [_Link(c, link, slot, system) for c, link in links]
        self.signals = [(fn, [slot[t] for t in targets]) for fn, targets in self.signals_spec]
        # An actuator link with neither loss nor delay (and no sensor delay upstream) is a plain
        # connection: the command is written with the plant's other inputs, no queue.
        delayed_sensor = {lk.dst_inst for lk in self.links if lk.kind == "sensor" and lk.delayed}
        for lk in self.links:
            lk.direct = lk.kind == "actuator" and not lk.lossy and not lk.delayed \
                and lk.src_inst not in delayed_sensor and sc.ordering == "gauss-seidel"
        for inst in insts.values():
            inst.sensors = [lk for lk in self.links if lk.dst_inst == inst.name
                            and (lk.kind != "actuator" or lk.direct)]
            inst.commands = [lk for lk in self.links if lk.src_inst == inst.name
                             and lk.kind == "actuator" and not lk.direct]
            inst.actuator_links = [lk for lk in self.links if lk.dst_inst == inst.name
                                   and lk.kind == "actuator" and not lk.direct]
            direct = {lk.conn.dst.split(".", 1)[1] for lk in self.links
                      if lk.dst_inst == inst.name and lk.direct}
            inst.inputs += [v for v in inst.actuated if v in direct]
            inst.held = [(slot[f"{inst.name}.{v}"], slot[f"held:{inst.name}.{v}"]) for v in inst.actuated]
            inst.held_direct = [pair for v, pair in zip(inst.actuated, inst.held) if v in direct]
        self.flag_of_error: dict[str, str] = {}
        for lk in self.links:
            if lk.kind == "sensor" and lk.link is not None:
                for e in sc.metrics.model_error:
                    if e.split(".", 1)[0] == lk.dst_inst:
                        self.flag_of_error[e] = f"{lk.conn.dst}.lost"
        self.n_lost = {"sensor": 0, "actuator": 0}

    def _compile_io(self, system: System) -> None:
        """Value references and slots of every batched FMI get/set (after instantiation)."""
        slot = self.slot
        for inst in self.insts.values():
            inst.slave = system.slaves[inst.name]
            s = inst.slave
            inst.reads, inst.writes = [], []
            for names, out, make in ((inst.outputs, inst.reads, s.raw_getter),
                                     (inst.inputs, inst.writes, s.raw_setter)):
                by_type: dict[str, tuple[list, list]] = {}
                for n in names:
                    v = s.fmu.variables[n]
                    vrs, slots = by_type.setdefault(v.type, ([], []))
                    vrs.append(v.value_reference)
                    slots.append(slot[f"{inst.name}.{n}"])
                for typ, (vrs, slots) in by_type.items():
                    if typ not in ("Real", "Integer", "Boolean"):
                        raise ScenarioError(self.scenario.file, f"instances.{inst.name}",
                                            f"variables of type {typ} cannot be exchanged ({names[0]})")
                    out.append([make(typ, vrs), slots, typ, None])   # last: values last set
            inst.do_step = s.raw_do_step()
            flag = inst.spec.substep_flag
            inst.flag_vr = [s.fmu.variables[flag].value_reference] if flag else None
            inst.set_boolean = s.set_boolean
            inst.setters = {"Real": s.set_real, "Integer": s.set_integer, "Boolean": s.set_boolean}

    # .................................................................. helpers
    def _read(self, inst: _Instance, t: float) -> None:
        vals = self.vals
        for get, slots, typ, _ in inst.reads:
            got = get()
            if typ == "Real":
                for i, n in enumerate(slots):
                    x = got[i]
                    if x - x != 0.0:                      # nan or +-inf
                        name = next(k for k, v in self.slot.items() if v == n)
                        raise NonFiniteOutput(inst.name, f"output {name} = {x!r}", t, None,
                                              detail="a non-finite value")
                    vals[n] = x
            else:                                         # Integer, Boolean (0/1)
                for i, n in enumerate(slots):
                    vals[n] = got[i]

    def _write(self, inst: _Instance) -> None:
        """Set the inputs whose values changed since they were last set (an FMU keeps its
        inputs between steps)."""
        vals = self.vals
        for w in inst.writes:
            values = [vals[n] for n in w[1]]
            if values != w[3]:
                w[0](values)
                w[3] = values

    def _sense(self, inst: _Instance, t: float, vals: list) -> None:
        """Deliver the sensor (and ideal) connections of ``inst`` for the step at t."""
        inst.sensor_delay = 0.0
        for lk in inst.sensors:
            if lk.direct:
                vals[lk.dst] = vals[lk.src]
                continue
            if not lk.lossy:
                vals[lk.dst] = vals[lk.src]
                lost = False
            else:
                lost = lk.link.loss.lost(t)
                vals[lk.lost] = 1 if lost else 0
                if lost:
                    self.n_lost["sensor"] += 1
                else:
                    vals[lk.dst] = vals[lk.src]
            if lk.lost is not None and not lk.lossy:
                vals[lk.lost] = 0
            if lk.delayed and not lost:
                d = lk.link.delay()
                vals[lk.delay] = d
                if d > inst.sensor_delay:
                    inst.sensor_delay = d
            if lk.valid is not None:
                vals[lk.valid] = 0 if lost else 1

    def _send_commands(self, ctrl: _Instance, t: float, vals: list) -> None:
        for lk in ctrl.commands:
            dst = self.insts[lk.dst_inst]
            lost = lk.link.loss.lost(t) if lk.lossy else False
            vals[lk.lost] = 1 if lost else 0
            if lost:
                self.n_lost["actuator"] += 1
                vals[lk.delay] = 0.0
                continue
            delay = ctrl.sensor_delay + (lk.link.delay() if lk.delayed else 0.0)
            vals[lk.delay] = delay
            self._seq += 1
            heapq.heappush(dst.queue, (t + delay, self._seq, lk.dst, vals[lk.src], t, lk.vr, lk.type))

    def _apply_arrivals(self, inst: _Instance, until: float) -> None:
        q, vals = inst.queue, self.vals
        while q and q[0][0] <= until:
            _, _, dst, value, sent, vr, typ = heapq.heappop(q)
            if sent >= inst.last_send.get(dst, -math.inf):    # never apply an older command
                inst.last_send[dst] = sent
                vals[dst] = value
                inst.setters[typ]([vr], [value])

    def _step_plant(self, inst: _Instance, t: float, h: float) -> None:
        end = t + h
        vals = self.vals
        self._apply_arrivals(inst, t + MIN_SUBSTEP_S)
        for src, held in inst.held:                     # the command held at t_k
            vals[held] = vals[src]
        flag = inst.flag_vr
        t_cur = t
        q = inst.queue
        while q and q[0][0] < end - MIN_SUBSTEP_S:
            arrival = q[0][0]
            if arrival - t_cur >= MIN_SUBSTEP_S:
                if flag:
                    inst.set_boolean(flag, [False])
                self._do_step(inst, t_cur, arrival - t_cur)
                t_cur = arrival
            self._apply_arrivals(inst, arrival)
        if flag and t_cur > t:
            inst.set_boolean(flag, [True])
        self._do_step(inst, t_cur, end - t_cur)

    def _do_step(self, inst: _Instance, t: float, h: float) -> None:
        """doStep; a plant that discards a step (without an error in its log) is retried from
        its last successful time with halved steps, up to ``max_discard_retries`` halvings."""
        try:
            inst.do_step(t, h)
            return
        except FMICallException as exc:
            if exc.status != 2 or inst.controller or inst.slave.errors_since(self._log_mark(inst)):
                raise
        end = t + h
        t_cur, step = self._last_successful(inst, t), h / 2
        for _ in range(self.max_discard_retries):
            try:
                while t_cur < end - MIN_SUBSTEP_S:
                    dt = min(step, end - t_cur)
                    inst.do_step(t_cur, dt)
                    t_cur += dt
                self.n_discard_retries += 1
                return
            except FMICallException as exc:
                if exc.status != 2 or inst.slave.errors_since(self._log_mark(inst)):
                    raise
                t_cur, step = self._last_successful(inst, t_cur), step / 2
        raise FMUError(inst.name, "fmi2DoStep", t_cur, 2,
                       [f"discarded doStep at t = {t_cur:.9g} s after {self.max_discard_retries} retries"
                        f" with halved steps (down to {step * 2:.3g} s)"]
                       + [r.message for r in inst.slave.since(self._log_mark(inst))][-3:]) from None

    def _log_mark(self, inst: _Instance) -> int:
        return getattr(inst, "log_mark", 0)

    def _last_successful(self, inst: _Instance, default: float) -> float:
        try:
            return float(inst.slave._slave.getRealStatus(2))       # fmi2LastSuccessfulTime
        except Exception:
            return default

    # .................................................................. run
    def run(self) -> RunResult:
        sc = self.scenario
        wall0 = time.perf_counter()
        system = System(sc, self.fmu_dir, fmu_loader=self.fmu_loader, build=self.build)
        status, error, where = "ok", None, None
        recorder = metrics = None
        try:
            self._build_loop(system)
            system.instantiate(float(self.times[0]))
            self._compile_io(system)
        except FMUError as exc:     # a parameter out of range, a failing instantiation: no run
            system.close()
            raise ScenarioError(sc.file, "instances", f"set-up failed: {exc}") from None
        except BaseException:
            system.close()
            raise
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            for stale in ("results.csv", "metrics.json"):
                (self.out_dir / stale).unlink(missing_ok=True)
            write_json(self.out_dir / "scenario.json", {"file": str(sc.file), **sc.raw})
            recorder = Recorder(self.out_dir / "results.csv", self.columns, flush_every=self.flush_every)
            metrics = MetricsAccumulator(self.columns, sc.metrics, valid_flag_of=self.flag_of_error)
            loop0 = time.perf_counter()
            watchdog = self._watchdog(recorder, wall0)
            try:
                where = self._loop(recorder, metrics, wall0)
            finally:
                self.loop_wall_s = time.perf_counter() - loop0
                if watchdog is not None:
                    watchdog.cancel()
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
            "n_lost": sum(self.n_lost.values()),
            "n_lost_sensor": self.n_lost["sensor"],
            "n_lost_actuator": self.n_lost["actuator"],
            "n_discard_retries": self.n_discard_retries,
            "wall_time_s": time.perf_counter() - wall0,
            "loop_wall_s": getattr(self, "loop_wall_s", None),
            "status": status,
            "scenario": sc.name,
            "seed": sc.seed,
            "fmu_kind": sc.fmu_kind,
        })
        if error:
            result["error"] = error
            result["stopped_at_s"] = where
        write_json(self.out_dir / "metrics.json", result)
        if self.plots and recorder is not None and recorder.n_rows > 1:
            from .plots import plot_run
            plot_run(self.out_dir, sc, self.columns)
        return RunResult(status, self.out_dir, result, error, system.rebuilt)

    def _watchdog(self, recorder: Recorder, wall0: float):
        if not (self.hard_timeout and self.max_wall_time):
            return None

        def fire():
            try:
                t = getattr(self, "_t", None)
                recorder.close()
                write_json(self.out_dir / "metrics.json", {
                    "status": "timeout", "n_steps": recorder.n_rows, "stopped_at_s": t,
                    "wall_time_s": time.perf_counter() - wall0, "scenario": self.scenario.name,
                    "error": f"wall-clock limit of {self.max_wall_time:g} s: an FMU call at t = {t} s"
                             f" did not return within {self.hard_grace_s:g} s more; process stopped"})
                print(f"emc-cosim: run stopped: wall-clock limit of {self.max_wall_time:g} s, an FMU call"
                      f" at t = {t} s did not return; the results up to there are in"
                      f" {self.out_dir}/results.csv", file=sys.stderr, flush=True)
            finally:
                os._exit(124)

        timer = threading.Timer(self.max_wall_time + self.hard_grace_s - (time.perf_counter() - wall0), fire)
        timer.daemon = True
        timer.start()
        return timer

    def _loop(self, recorder: Recorder, metrics: MetricsAccumulator, wall0: float):
        times = self.times
        insts = list(self.insts.values())
        controllers = [i for i in insts if i.controller]
        plants = [i for i in insts if not i.controller]
        jacobi = self.scenario.ordering == "jacobi"
        vals, slot = self.vals, self.slot
        for inst in insts:
            for n in inst.inputs + inst.actuated:
                var = inst.slave.fmu.variables[n]
                value = var.start if var.start is not None else (0.0 if var.type == "Real" else 0)
                vals[slot[f"{inst.name}.{n}"]] = int(value) if var.type == "Boolean" else value
        for lk in self.links:
            if getattr(lk, "direct", False):
                vals[lk.lost] = 0
                vals[lk.delay] = 0.0
        t0 = float(times[0])
        current = None
        try:
            for inst in insts:
                current = inst
                self._read(inst, t0)
        except FMICallException as exc:
            raise current.slave.failure(exc, t0) from None
        self._seq = 0
        limit = self.max_wall_time
        pre_slots, post_slots, signals = self.pre_slots, self.post_slots, self.signals
        add_row, add_metrics = recorder.add, metrics.add
        read, write, sense, send = self._read, self._write, self._sense, self._send_commands
        step_plant, do_step = self._step_plant, self._do_step
        last_flush = time.perf_counter()
        for k in range(len(times) - 1):
            t = float(times[k])
            h = float(times[k + 1]) - t
            self._t = t
            for fn, slots in signals:                   # reference signals, sampled at t_k
                for n, value in zip(slots, fn(t)):
                    vals[n] = value
            row = [t, h]
            row += [vals[n] for n in pre_slots]         # plant outputs at t_k
            try:
                if jacobi:
                    snapshot = list(vals)
                    for inst in insts:
                        current = inst
                        sense(inst, t, snapshot)
                    for inst in controllers:            # commands of t_{k-1} go out now
                        current = inst
                        send(inst, t, snapshot)
                    vals[:] = snapshot
                    for inst in insts:
                        current = inst
                        inst.log_mark = inst.slave.n_logged
                        write(inst)
                        if inst.actuator_links:
                            step_plant(inst, t, h)
                        else:
                            do_step(inst, t, h)
                    for inst in insts:
                        current = inst
                        read(inst, t + h)
                else:
                    for inst in controllers:
                        current = inst
                        inst.log_mark = inst.slave.n_logged
                        sense(inst, t, vals)
                        write(inst)
                        inst.do_step(t, h)
                        read(inst, t + h)
                        send(inst, t, vals)
                    for inst in plants:
                        current = inst
                        inst.log_mark = inst.slave.n_logged
                        sense(inst, t, vals)
                        write(inst)
                        for src, held in inst.held_direct:
                            vals[held] = vals[src]
                        if inst.actuator_links:
                            step_plant(inst, t, h)
                        else:
                            do_step(inst, t, h)
                        read(inst, t + h)
            except FMICallException as exc:
                raise current.slave.failure(exc, t, getattr(current, 'log_mark', None)) from None
            row += [vals[n] for n in post_slots]
            add_row(row)
            add_metrics(row)
            now = time.perf_counter()
            if now - last_flush > 1.0:                  # at most a second of rows in memory
                recorder.flush()
                last_flush = now
            if limit is not None and now - wall0 > limit:
                raise _Timeout(f"wall-clock limit of {limit:g} s reached at t = {t + h:.6g} s", t + h)
        return float(times[-1])


class _Timeout(Exception):
    def __init__(self, message: str, t: float):
        super().__init__(message)
        self.time = t


def run_scenario(scenario: Scenario, out_dir: Path, **kwargs) -> RunResult:
    return Master(scenario, out_dir, **kwargs).run()
