"""The rare paths of a step, out of the hot loop: lossy or delayed links (the network's
packets of each step), commands queued at their plant and the communication points their
arrivals insert, and the retry of a step a plant discarded.
"""

from __future__ import annotations

import ctypes
import heapq
import math

from fmpy.fmi1 import FMICallException

from .binding import Live, Run
from .fmu import FMUError

MIN_SUBSTEP_S = 1e-9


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
