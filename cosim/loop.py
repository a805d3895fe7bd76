"""The execution of a run: the plan bound to the live FMUs, and the two stepping loops.

* **Gauss-Seidel** (:func:`gauss_seidel`, the default): at t_k the controllers step first,
  from the plants' outputs at t_k (through the sensor links), then the plants step over
  [t_k, t_{k+1}] with the commands just computed: a digital controller with zero computation
  time, no artificial delay.
* **Jacobi** (:func:`jacobi`): every FMU steps from the values available at t_k; the plants
  use the commands of t_{k-1}, one interval of delay.

Each loop runs one block of communication points and appends one results row (a tuple, in
the plan's column order) per step. The loops are the hot path of the whole product: they are
written flat, with every attribute looked up once per block, values moved between the flat
slot list and the FMUs' argument buffers by slices, and FMI functions called through ctypes
directly. What is rare (lossy or delayed links, queued commands, discarded steps, non-finite
outputs) leaves the loop through one test and is handled by the functions below it.
"""

from __future__ import annotations

import ctypes
import heapq
import math
from operator import itemgetter

from fmpy.fmi1 import FMICallException

from .fmu import FMUError
from .network import Link
from .plan import INTERVAL, TIME, Plan

MIN_SUBSTEP_S = 1e-9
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


def gauss_seidel(run: Run, times: list, signals: list, rows: list, clock, deadline: float) -> int:
    """Steps ``times[0] .. times[-2]`` (each over the interval to the next point), controllers
    then plants, a row per step appended to ``rows`` (a flat ``array('d')``); ``signals`` are the reference values sampled at
    those times (:meth:`Run.sample_signals`). Returns how many steps it made, fewer when
    ``clock()`` passed ``deadline`` (time to flush the rows, or the run's wall-clock limit).

    Dense on purpose (the hot path, see the module docstring): per step and FMU, the sensor
    copies, the inputs that changed, doStep, the outputs, with every lookup done before the
    loop (the tuples of Run.steps) and the rare cases one test away.
    """
    vals, pre_get, post_get, extend = run.vals, run.pre, run.post, rows.extend
    ctrls, plants = run.steps(run.controllers), run.steps(run.plants)
    t_arg, h_arg, true = ctypes.c_double(), ctypes.c_double(), ctypes.c_int(1)
    k, inst = 0, None
    try:
        for k in range(len(times) - 1):
            t = times[k]
            h = times[k + 1] - t
            run.t = vals[TIME] = t_arg.value = t
            vals[INTERVAL] = h_arg.value = h
            for s, values in signals:            # reference signals, sampled at t_k
                vals[s] = values[k]
            pre = pre_get(vals)                  # plant outputs at t_k
            for inst, slave, copies, networked, writes, do_step, comp, reads, commands, held, \
                    queued in ctrls:
                inst.mark = slave.n_logged
                for d, s in copies:
                    vals[d] = vals[s]
                if networked:
                    sense(run, inst, k, t)
                for w in writes:                 # the inputs that changed since last set
                    new = vals[w[5]:w[6]]
                    if new != w[7]:
                        w[4][:] = new
                        status = w[0](comp, w[2], w[3], w[4])
                        if status > 1:
                            raise FMICallException(w[8], status)
                        w[7] = new
                status = do_step(comp, t_arg, h_arg, true)
                if status > 1:
                    raise FMICallException("fmi2DoStep", status)
                for fn, _, vr, n, buf, a, b, real, batch in reads:
                    status = fn(comp, vr, n, buf)
                    if status > 1:
                        raise FMICallException(f"fmi2Get{batch.type}", status)
                    got = buf[:]
                    if real:
                        x = sum(got)
                        if x - x != 0.0:         # nan or inf among them (or a sum overflowing)
                            _check_finite(run, inst, batch, got, t + h)
                    vals[a:b] = got
                if commands:
                    send(run, inst, k, t)
            for inst, slave, copies, networked, writes, do_step, comp, reads, commands, held, \
                    queued in plants:
                inst.mark = slave.n_logged
                for d, s in copies:
                    vals[d] = vals[s]
                if networked:
                    sense(run, inst, k, t)
                for w in writes:
                    new = vals[w[5]:w[6]]
                    if new != w[7]:
                        w[4][:] = new
                        status = w[0](comp, w[2], w[3], w[4])
                        if status > 1:
                            raise FMICallException(w[8], status)
                        w[7] = new
                for src, dst in held:            # the command held at t_k
                    vals[dst] = vals[src]
                if queued:
                    step_queued(run, inst, t, h)
                else:
                    status = do_step(comp, t_arg, h_arg, true)
                    if status > 1:
                        retry_discarded(run, inst, t, h, status)
                for fn, _, vr, n, buf, a, b, real, batch in reads:
                    status = fn(comp, vr, n, buf)
                    if status > 1:
                        raise FMICallException(f"fmi2Get{batch.type}", status)
                    got = buf[:]
                    if real:
                        x = sum(got)
                        if x - x != 0.0:
                            _check_finite(run, inst, batch, got, t + h)
                    vals[a:b] = got
            extend(pre)
            extend(post_get(vals))
            if not k & 15 and clock() > deadline:
                return k + 1
    except BaseException:
        run.current = inst                       # who failed, for the error's messages
        raise
    return len(times) - 1


def jacobi(run: Run, times: list, signals: list, rows: list, clock, deadline: float) -> int:
    """As :func:`gauss_seidel`, but every FMU steps from the values of t_k: the sensor and
    command packets of t_k are formed from one snapshot before anything steps."""
    vals, pre_get, post_get = run.vals, run.pre, run.post
    insts, ctrls, extend = run.insts, run.controllers, rows.extend
    for k in range(len(times) - 1):
        t = times[k]
        h = times[k + 1] - t
        run.t = vals[TIME] = t
        vals[INTERVAL] = h
        for s, values in signals:
            vals[s] = values[k]
        pre = pre_get(vals)
        snapshot = list(vals)
        run.vals = snapshot                      # sense and send read the values of t_k
        for inst in insts:
            run.current = inst
            for d, s in inst.copies:
                snapshot[d] = snapshot[s]
            if inst.networked:
                sense(run, inst, k, t)
        for inst in ctrls:                       # commands of t_{k-1} go out now
            run.current = inst
            if inst.commands:
                send(run, inst, k, t)
        vals[:] = snapshot
        run.vals = vals
        for inst in insts:
            run.current = inst
            inst.mark = inst.slave.n_logged
            write(run, inst)
            if inst.plan.queued:
                step_queued(run, inst, t, h)
            else:
                status = inst.do_step(inst.comp, t, h, 1)
                if status > 1:
                    retry_discarded(run, inst, t, h, status)
        for inst in insts:
            run.current = inst
            read(run, inst, t + h)
        extend(pre)
        extend(post_get(vals))
        if clock() > deadline:
            return k + 1
    return len(times) - 1


# ------------------------------------------------------------------ the rare paths
def sense(run: Run, inst: Live, k: int, t: float) -> None:
    """Deliver the lossy or delayed sensor links of ``inst`` for the step ``k`` at ``t``."""
    vals = run.vals
    inst.sensor_delay = 0.0
    for lk in inst.networked:
        lp = lk.plan
        lost = lk.lost_now[k] if lp.lossy else False
        if lp.lossy:
            vals[lp.lost] = 1 if lost else 0
        if lost:
            run.n_lost["sensor"] += 1
        else:
            vals[lp.dst] = vals[lp.src]
        if lp.delayed and not lost:
            d = next(lk.delays)
            vals[lp.delay] = d
            if d > inst.sensor_delay:
                inst.sensor_delay = d
        if lp.valid is not None:
            vals[lp.valid] = 0 if lost else 1


def send(run: Run, ctrl: Live, k: int, t: float) -> None:
    """Queue the commands of ``ctrl`` at ``t`` at their plants (or lose them)."""
    vals = run.vals
    for lk in ctrl.commands:
        lp = lk.plan
        dst = lk.dst_live
        lost = lk.lost_now[k] if lp.lossy else False
        vals[lp.lost] = 1 if lost else 0
        if lost:
            run.n_lost["actuator"] += 1
            vals[lp.delay] = 0.0
            continue
        delay = ctrl.sensor_delay + next(lk.delays)
        vals[lp.delay] = delay
        run.seq += 1
        heapq.heappush(dst.queue, (t + delay, run.seq, lp.dst, vals[lp.src], t, lp.vr, lp.type))


def _apply_arrivals(run: Run, inst: Live, until: float) -> None:
    q, vals = inst.queue, run.vals
    while q and q[0][0] <= until:
        _, _, dst, value, sent, vr, typ = heapq.heappop(q)
        if sent >= inst.last_send.get(dst, -math.inf):    # never apply an older command
            inst.last_send[dst] = sent
            vals[dst] = value
            inst.setters[typ]([vr], [value])


def step_queued(run: Run, inst: Live, t: float, h: float) -> None:
    """A plant with queued commands: each arrival inside [t, t + h) is a communication point
    inserted for it alone (its sub-step flag false on the inserted sub-steps)."""
    end = t + h
    vals = run.vals
    _apply_arrivals(run, inst, t + MIN_SUBSTEP_S)
    for src, held in inst.plan.held:             # the command held at t_k
        vals[held] = vals[src]
    t_cur, q, flag = t, inst.queue, inst.flag
    while q and q[0][0] < end - MIN_SUBSTEP_S:
        arrival = q[0][0]
        if arrival - t_cur >= MIN_SUBSTEP_S:
            if flag is not None:
                _set_flag(inst, False)
            _step(run, inst, t_cur, arrival - t_cur)
            t_cur = arrival
        _apply_arrivals(run, inst, arrival)
    if flag is not None and t_cur > t:
        _set_flag(inst, True)
    _step(run, inst, t_cur, end - t_cur)


def _set_flag(inst: Live, value: bool) -> None:
    status = inst.set_boolean(inst.comp, inst.flag, 1, (ctypes.c_int * 1)(1 if value else 0))
    if status > 1:
        raise FMICallException("fmi2SetBoolean", status)


def _step(run: Run, inst: Live, t: float, h: float) -> None:
    status = inst.do_step(inst.comp, t, h, 1)
    if status > 1:
        retry_discarded(run, inst, t, h, status)


def retry_discarded(run: Run, inst: Live, t: float, h: float, status: int) -> None:
    """A plant that discarded a step (fmi2Discard without an error in its log) is stepped
    again from its last successful time with halved steps, up to ``max_discard_retries``
    halvings; any other failure is raised."""
    if status != 2 or inst.controller or inst.slave.errors_since(inst.mark):
        raise FMICallException("fmi2DoStep", status)
    end = t + h
    t_cur, step = _last_successful(inst, t), h / 2
    for _ in range(run.max_discard_retries):
        try:
            while t_cur < end - MIN_SUBSTEP_S:
                dt = min(step, end - t_cur)
                status = inst.do_step(inst.comp, t_cur, dt, 1)
                if status > 1:
                    raise FMICallException("fmi2DoStep", status)
                t_cur += dt
            run.n_discard_retries += 1
            return
        except FMICallException as exc:
            if exc.status != 2 or inst.slave.errors_since(inst.mark):
                raise
            t_cur, step = _last_successful(inst, t_cur), step / 2
    raise FMUError(inst.name, "fmi2DoStep", t_cur, 2,
                   [f"discarded doStep at t = {t_cur:.9g} s after {run.max_discard_retries} retries"
                    f" with halved steps (down to {step * 2:.3g} s)"]
                   + [r.message for r in inst.slave.since(inst.mark)][-3:])


def _last_successful(inst: Live, default: float) -> float:
    try:
        return float(inst.slave._slave.getRealStatus(2))       # fmi2LastSuccessfulTime
    except Exception:
        return default
