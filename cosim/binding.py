"""The plan of a run bound to its live FMUs (:class:`Run`): per instance the ctypes calls of its
batched gets and sets, its links and command queue; per link its network process; and the
flat list of value slots the loops of ``cosim.loop`` work on.

The FMI functions are called without ctypes prototypes, with arguments that are ctypes objects
already (component pointer, value-reference arrays, sizes): ctypes then converts nothing,
where fmpy's prototypes convert and check each argument of each call (~0.3 µs of a ~0.7 µs
call); the same C function is called with the same values.
"""

from __future__ import annotations

import ctypes
import math
from operator import itemgetter

from fmpy.fmi1 import FMICallException

from .fmu import FMUError
from .network import Link
from .plan import Plan

_CTYPES = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}


class NonFiniteOutput(FMUError):
    """An FMU output a NaN or an infinity."""


class _Raw(ctypes._CFuncPtr):
    """An FMI function called with arguments that are ctypes objects already: ctypes then
    converts nothing (fmpy's prototypes make every call check and convert each argument,
    ~0.3 µs of a ~0.7 µs call). The loop keeps the objects (component pointer, sizes, t and h)
    and refills them, so the same C call is made."""

    _flags_ = ctypes._FUNCFLAG_CDECL
    _restype_ = ctypes.c_int


def _raw(fn) -> _Raw:
    """The function of fmpy's ``fn`` (same library, same address) without prototype."""
    return _Raw(ctypes.cast(fn, ctypes.c_void_p).value)


class Live:
    """One instance bound to its slave: the ctypes calls of its batches, its links, its queue."""

    def __init__(self, ip, slave, links: list):
        functions, comp = slave._slave._functions, slave._slave.component
        self.plan, self.name, self.slave, self.controller = ip, ip.name, slave, ip.controller
        self.do_step = functions["fmi2DoStep"]            # for the rare paths (floats)
        self.comp = comp
        self.raw_step, self.ptr = _raw(functions["fmi2DoStep"]), ctypes.c_void_p(comp)
        self.reads = [(_raw(functions[f"fmi2Get{b.type}"]), self.ptr,
                       (ctypes.c_uint * len(b.vrs))(*b.vrs), ctypes.c_size_t(len(b.vrs)),
                       (_CTYPES[b.type] * len(b.vrs))(), b.start, b.stop, b.type == "Real", b)
                      for b in ip.reads]
        self.writes = [[_raw(functions[f"fmi2Set{b.type}"]), self.ptr,
                        (ctypes.c_uint * len(b.vrs))(*b.vrs), ctypes.c_size_t(len(b.vrs)),
                        (_CTYPES[b.type] * len(b.vrs))(), b.start, b.stop, None,
                        f"fmi2Set{b.type}"] for b in ip.writes]
        sensors = [links[i] for i in ip.sensors]
        self.copies = [(lk.plan.dst, lk.plan.src) for lk in sensors
                       if not (lk.plan.lossy or lk.plan.delayed)]
        self.networked = [lk for lk in sensors if lk.plan.lossy or lk.plan.delayed]
        self.commands = [links[i] for i in ip.commands]
        self.queue: list = []
        self.last_send: dict[int, float] = {}
        self.sensor_delay = 0.0
        self.mark = 0
        self.flag = (ctypes.c_uint * 1)(ip.substep_flag) if ip.substep_flag is not None else None
        self.set_boolean = functions["fmi2SetBoolean"]
        self.setters = {"Real": slave.set_real, "Integer": slave.set_integer,
                        "Boolean": slave.set_boolean}


class LiveLink:
    """A connection bound to its network process; per block, the packets lost and the delays
    of the delivered ones, drawn in one go (the same streams as one packet at a time)."""

    def __init__(self, lp, link: Link | None):
        self.plan, self.link = lp, link
        self.lost_now: list = []
        self.delays = iter(())
        self.dst_live: Live | None = None

    def draw(self, times) -> None:
        """The losses and delays of the packets sent at ``times`` (one per step)."""
        lp, link = self.plan, self.link
        lost = link.loss.draw(times) if lp.lossy else None
        self.lost_now = lost.tolist() if lost is not None else []
        if lp.delayed or lp.kind == "actuator":
            n = len(times) - (int(lost.sum()) if lost is not None else 0)
            self.delays = iter(link.delay.draw(n).tolist() if lp.delayed else [0.0] * n)


def _getter(slots: tuple[int, ...]):
    """vals -> a tuple of the values at ``slots`` (also for 0 or 1 slot)."""
    if len(slots) == 0:
        return lambda vals: ()
    if len(slots) == 1:
        s = slots[0]
        return lambda vals: (vals[s],)
    return itemgetter(*slots)


class Run:
    """The plan of a run bound to its FMUs and network processes, with the flat slot list."""

    def __init__(self, plan: Plan, slaves: dict, network: dict, signals: list, *,
                 max_discard_retries: int = 8):
        self.plan = plan
        self.vals: list = [0.0] * plan.n_slots
        self.links = [LiveLink(lp, network.get(lp.index)) for lp in plan.links]
        self.insts = [Live(ip, slaves[ip.name], self.links) for ip in plan.instances]
        by_name = {i.name: i for i in self.insts}
        for lk in self.links:
            lk.dst_live = by_name[lk.plan.dst_inst]
        self.controllers = [i for i in self.insts if i.controller]
        self.plants = [i for i in self.insts if not i.controller]
        self.signals = signals                    # (callable t -> values, target slots)
        self.pre, self.post = _getter(plan.pre), _getter(plan.post)
        self.n_lost = {"sensor": 0, "actuator": 0}
        self.n_discard_retries = 0
        self.max_discard_retries = max_discard_retries
        self.seq = 0
        self.t = None                             # the step under way (for watchdogs)
        self.current: Live | None = None          # the instance being called (for errors)

    def start(self, t0: float) -> None:
        """Start values of every input, the constant flags of ideal links, outputs at t0."""
        vals = self.vals
        for inst in self.insts:
            for s, value in inst.plan.starts:
                vals[s] = value
        for lk in self.links:
            lp = lk.plan
            if lp.lost is not None and not lp.lossy:
                vals[lp.lost] = 0
            if lp.delay is not None and lp.direct:
                vals[lp.delay] = 0.0
            if lp.valid is not None and not lp.lossy:
                vals[lp.valid] = 1
        self.t = t0
        for inst in self.insts:
            self.current = inst
            inst.mark = inst.slave.n_logged
            read(self, inst, t0)

    def draw_network(self, times) -> None:
        """The packets of the steps at ``times`` (a block's points but its last)."""
        for lk in self.links:
            if lk.link is not None and (lk.plan.lossy or lk.plan.delayed or lk.plan.kind == "actuator"):
                lk.draw(times)

    def steps(self, insts: list) -> list[tuple]:
        """Per instance, everything the loop touches, in the order the loop unpacks it."""
        return [(i, i.slave, i.copies, i.networked, i.writes, i.raw_step, i.ptr, i.reads,
                 i.commands, i.plan.held_direct, i.plan.queued) for i in insts]

    def sample_signals(self, times) -> list[tuple[int, list]]:
        """The reference signals at each of ``times`` (in order, once each: a signal may
        integrate), as (slot, values) per signal target."""
        out = []
        for fn, slots in self.signals:
            values = [fn(t) for t in times]
            out += [(s, [v[i] for v in values]) for i, s in enumerate(slots)]
        return out

    def failure(self, exc: FMICallException) -> FMUError:
        inst = self.current
        return inst.slave.failure(exc, self.t, inst.mark)


def _check_finite(run: Run, inst: Live, batch, got, t: float) -> None:
    for name, x in zip(batch.names, got):
        if not math.isfinite(x):
            raise NonFiniteOutput(inst.name, f"output {inst.name}.{name} = {x!r}", t, None,
                                  detail="a non-finite value")


def read(run: Run, inst: Live, t: float) -> None:
    """Outputs of ``inst`` into the slot list (a NaN or infinity is an error)."""
    vals = run.vals
    for fn, comp, vr, n, buf, a, b, real, batch in inst.reads:
        status = fn(comp, vr, n, buf)
        if status > 1:
            raise FMICallException(f"fmi2Get{batch.type}", status)
        got = buf[:]
        if real:
            s = sum(got)
            if s - s != 0.0:                 # nan or inf among them (or an overflowing sum)
                _check_finite(run, inst, batch, got, t)
        vals[a:b] = got


def write(run: Run, inst: Live) -> None:
    """Set the inputs of ``inst`` whose values changed since they were last set."""
    vals = run.vals
    for w in inst.writes:
        new = vals[w[5]:w[6]]
        if new != w[7]:
            w[4][:] = new
            status = w[0](w[1], w[2], w[3], w[4])
            if status > 1:
                raise FMICallException(w[8], status)
            w[7] = new
