"""The plan of a run: what the loop does at every communication point, compiled once from the
scenario and the FMUs' model descriptions, as plain data (no FMU is touched, so it is testable
without one).

Every value the loop moves lives at a fixed *slot* of one flat list: the variables it reads
and writes, the 'held at t_k' copy of each actuated input, the network flags, and the time
and interval of the step (slots 0 and 1). A results row is the time, the interval, the plant
outputs at t_k (taken before the plants step) and then everything at t_k after the step
(controller outputs, inputs, held commands, network flags), in the columns of
:attr:`Plan.columns`.

Slots are allocated so that each batched FMI get or set (one per FMI type and instance) reads
or writes a contiguous range: the loop moves a whole batch with one slice.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from .network import has_delay
from .scenario import Scenario, ScenarioError

TIME, INTERVAL = 0, 1            # slots of t_k and h_k


@dataclass(frozen=True)
class Batch:
    """One batched FMI get or set: variables of one type, at slots ``start`` .. ``stop - 1``."""

    type: str                    # Real | Integer | Boolean
    names: tuple[str, ...]
    vrs: tuple[int, ...]
    start: int
    stop: int


@dataclass(frozen=True)
class LinkPlan:
    """A connection: slots of both ends and of its flags, and how the network treats it."""

    index: int                   # position in the scenario's connections (its random streams)
    kind: str | None             # None (ideal), 'sensor' or 'actuator'
    src_inst: str
    dst_inst: str
    src: int
    dst: int
    valid: int | None            # Boolean input told whether a sensor packet arrived
    lost: int | None             # the '<dst>.lost' column
    delay: int | None            # the '<dst>.delay' column
    vr: int                      # of the destination input
    type: str
    lossy: bool
    delayed: bool
    direct: bool                 # an actuator link with no loss, delay or upstream delay (GS)


@dataclass(frozen=True)
class InstancePlan:
    name: str
    controller: bool
    reads: tuple[Batch, ...]     # outputs (and recorded variables), after each step
    writes: tuple[Batch, ...]    # inputs: connections, signals, valid flags, direct commands
    starts: tuple[tuple[int, Any], ...]   # (slot, start value) of every input
    sensors: tuple[int, ...]     # links delivered to it before it steps (indices into links)
    commands: tuple[int, ...]    # actuator links it sends (queued)
    queued: bool                 # it receives queued commands (a plant with actuator links)
    held: tuple[tuple[int, int], ...]        # (input slot, held slot) of actuated inputs
    held_direct: tuple[tuple[int, int], ...]
    substep_flag: int | None     # value reference of the Boolean input false on sub-steps


@dataclass(frozen=True)
class Plan:
    columns: tuple[str, ...]
    n_slots: int
    slots: Mapping[str, int]
    pre: tuple[int, ...]         # row slots before the step: time, interval, plant outputs
    post: tuple[int, ...]        # row slots after it
    instances: tuple[InstancePlan, ...]  # in the scenario's order
    links: tuple[LinkPlan, ...]
    signals: tuple[tuple[Any, tuple[int, ...]], ...]   # (SignalSpec, target slots)
    gauss_seidel: bool
    flag_of_error: Mapping[str, str]     # model-error column -> its measurement's 'lost' column

    @property
    def controllers(self) -> tuple[InstancePlan, ...]:
        return tuple(i for i in self.instances if i.controller)

    @property
    def plants(self) -> tuple[InstancePlan, ...]:
        return tuple(i for i in self.instances if not i.controller)


def _split(ref: str) -> tuple[str, str]:
    inst, var = ref.split(".", 1)
    return inst, var


def _io(sc: Scenario, variables) -> tuple[dict, dict, dict]:
    """Per instance: inputs, outputs (read after each step) and actuated inputs, in order."""
    names = [i.name for i in sc.instances]
    inputs = {n: [] for n in names}
    outputs = {n: [] for n in names}
    actuated = {n: [] for n in names}
    for c in sc.connections:
        (si, sv), (di, dv) = _split(c.src), _split(c.dst)
        outputs[si].append(sv)
        (actuated if c.link == "actuator" else inputs)[di].append(dv)
        if c.valid:
            vi, vv = _split(c.valid)
            inputs[vi].append(vv)
    for s in sc.signals:
        for target in s.targets:
            i, v = _split(target)
            inputs[i].append(v)
    m = sc.metrics
    extra = list(sc.record) + [r for pair in m.tracking for r in pair] + list(m.model_error) \
        + list(m.command) + list(sc.plots["xy"])
    for ref in extra:
        i, v = _split(ref)
        if variables[i][v].causality != "input" and v not in outputs[i]:
            outputs[i].append(v)
    for spec in sc.instances:
        n = spec.name
        outputs[n] = list(dict.fromkeys(outputs[n]))
        inputs[n] = list(dict.fromkeys(inputs[n]))
        if spec.substep_flag and spec.substep_flag in inputs[n]:
            raise ScenarioError(sc.file, f"instances.{n}.substep_flag",
                                "the flag input is already driven by a connection or signal")
    return inputs, outputs, actuated


def _flags(sc: Scenario) -> list[str]:
    flags = []
    for c in sc.connections:
        if c.link is not None:
            flags.append(f"{c.dst}.lost")
            if c.link == "actuator" or has_delay(sc.network[c.link]):
                flags.append(f"{c.dst}.delay")
    return flags


def _networked(sc: Scenario, c) -> tuple[bool, bool]:
    """(lossy, delayed) of a connection."""
    if c.link is None:
        return False, False
    spec = sc.network[c.link]
    return spec.loss.kind != "none" or bool(spec.loss.outages), has_delay(spec)


def _directs(sc: Scenario) -> set[int]:
    """Connections that are actuator links with no loss, no delay and no delayed measurement
    upstream, in Gauss-Seidel ordering: plain connections (no queue)."""
    if sc.ordering != "gauss-seidel":
        return set()
    delayed_sensor = {_split(c.dst)[0] for c in sc.connections
                      if c.link == "sensor" and _networked(sc, c)[1]}
    return {k for k, c in enumerate(sc.connections)
            if c.link == "actuator" and not any(_networked(sc, c))
            and _split(c.src)[0] not in delayed_sensor}


def _batches(sc: Scenario, names: list[str], inst: str, variables, slot_of) -> tuple[Batch, ...]:
    """The variables ``names`` grouped by FMI type (in order of first appearance)."""
    by_type: dict[str, list[str]] = {}
    for n in names:
        by_type.setdefault(variables[inst][n].type, []).append(n)
    out = []
    for typ, group in by_type.items():
        if typ not in ("Real", "Integer", "Boolean"):
            raise ScenarioError(sc.file, f"instances.{inst}", f"variables of type {typ} cannot be"
                                f" exchanged ({group[0]})")
        start = slot_of(f"{inst}.{group[0]}")
        for k, n in enumerate(group[1:], start=1):
            assert slot_of(f"{inst}.{n}") == start + k, "batches are allocated contiguously"
        out.append(Batch(typ, tuple(group), tuple(variables[inst][n].value_reference for n in group),
                         start, start + len(group)))
    return tuple(out)


def _start_value(var):
    value = var.start if var.start is not None else (0.0 if var.type == "Real" else 0)
    return int(value) if var.type == "Boolean" else value


def compile_plan(sc: Scenario, variables: Mapping[str, Mapping[str, Any]]) -> Plan:
    """The plan of ``sc`` for FMUs whose variables are ``variables[instance][name]`` (objects
    with ``value_reference``, ``type``, ``causality``, ``start``: cosim.fmu.Variable)."""
    inputs, outputs, actuated = _io(sc, variables)
    direct = _directs(sc)
    for k in direct:                       # a direct command is one more input of the plant
        di, dv = _split(sc.connections[k].dst)
        inputs[di] = inputs[di] + [dv]
    ctrl = {i.name: i.role == "controller" for i in sc.instances}
    names = [i.name for i in sc.instances]
    pre = [f"{n}.{v}" for n in names if not ctrl[n] for v in outputs[n]]
    post = [f"{n}.{v}" for n in names if ctrl[n] for v in outputs[n]]
    direct_vars = _direct_vars(sc, direct)
    post += [f"{n}.{v}" for n in names for v in inputs[n] if (n, v) not in direct_vars]
    post += [f"{n}.{v}" for n in names for v in actuated[n]]
    flags = _flags(sc)
    post += flags
    columns = ("time", "interval") + tuple(dict.fromkeys(pre + post))
    slots = _allocate(sc, names, inputs, outputs, actuated, flags, variables)
    slot_of = slots.__getitem__
    pre_keys = list(dict.fromkeys(pre))
    in_pre = set(pre_keys)
    post_keys = [k for k in dict.fromkeys(pre + post) if k not in in_pre]
    links = tuple(_link(sc, k, c, slots, variables, k in direct) for k, c in enumerate(sc.connections))
    instances = tuple(_instance(sc, spec, inputs, outputs, actuated, links, slots, variables, slot_of)
                      for spec in sc.instances)
    flag_of_error = {e: f"{sc.connections[lk.index].dst}.lost" for lk in links
                     if lk.kind == "sensor" for e in sc.metrics.model_error
                     if _split(e)[0] == lk.dst_inst}
    return Plan(columns=columns, n_slots=len(slots), slots=slots,
                pre=(TIME, INTERVAL) + tuple(slots[k] for k in pre_keys),
                post=tuple(slots.get(f"held:{k}", slots[k]) for k in post_keys),
                instances=instances, links=links,
                signals=tuple((s, tuple(slots[t] for t in s.targets)) for s in sc.signals),
                gauss_seidel=sc.ordering == "gauss-seidel", flag_of_error=flag_of_error)


def _direct_vars(sc: Scenario, direct: set[int]) -> set[tuple[str, str]]:
    return {_split(sc.connections[k].dst) for k in direct}


def _allocate(sc, names, inputs, outputs, actuated, flags, variables) -> dict[str, int]:
    """Slots: time, interval, then per instance its read batches and write batches (each
    contiguous), then actuated inputs, sub-step flags, held copies and network flags."""
    keys = ["time", "interval"]
    for n in names:
        for group in (outputs[n], inputs[n]):
            by_type: dict[str, list[str]] = {}
            for v in group:
                by_type.setdefault(variables[n][v].type, []).append(v)
            keys += [f"{n}.{v}" for vs in by_type.values() for v in vs]
    keys += [f"{n}.{v}" for n in names for v in actuated[n]]
    keys += [f"{i.name}.{i.substep_flag}" for i in sc.instances if i.substep_flag]
    keys += [f"held:{n}.{v}" for n in names for v in actuated[n]] + flags
    return {k: s for s, k in enumerate(dict.fromkeys(keys))}


def _link(sc, k, c, slots, variables, direct: bool) -> LinkPlan:
    (si, _), (di, dv) = _split(c.src), _split(c.dst)
    var = variables[di][dv]
    lossy, delayed = _networked(sc, c)
    return LinkPlan(index=k, kind=c.link, src_inst=si, dst_inst=di, src=slots[c.src],
                    dst=slots[c.dst], valid=slots[c.valid] if c.valid else None,
                    lost=slots.get(f"{c.dst}.lost"), delay=slots.get(f"{c.dst}.delay"),
                    vr=var.value_reference, type=var.type, lossy=lossy, delayed=delayed,
                    direct=direct)


def _instance(sc, spec, inputs, outputs, actuated, links, slots, variables, slot_of) -> InstancePlan:
    n = spec.name
    mine = [lk for lk in links if lk.dst_inst == n]
    held = tuple((slots[f"{n}.{v}"], slots[f"held:{n}.{v}"]) for v in actuated[n])
    direct_vars = {_split(sc.connections[lk.index].dst)[1] for lk in mine if lk.direct}
    starts = tuple((slots[f"{n}.{v}"], _start_value(variables[n][v]))
                   for v in dict.fromkeys(inputs[n] + actuated[n]))
    return InstancePlan(
        name=n, controller=spec.role == "controller",
        reads=_batches(sc, outputs[n], n, variables, slot_of),
        writes=_batches(sc, inputs[n], n, variables, slot_of), starts=starts,
        sensors=tuple(lk.index for lk in mine if lk.kind != "actuator" or lk.direct),
        commands=tuple(lk.index for lk in links if lk.src_inst == n and lk.kind == "actuator"
                       and not lk.direct),
        queued=any(lk.kind == "actuator" and not lk.direct for lk in mine),
        held=held,
        held_direct=tuple(pair for v, pair in zip(actuated[n], held) if v in direct_vars),
        substep_flag=variables[n][spec.substep_flag].value_reference if spec.substep_flag else None)
