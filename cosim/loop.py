"""The two stepping loops of a run, over the plan bound to its FMUs (``cosim.binding``).

* **Gauss-Seidel** (:func:`gauss_seidel`, the default): at t_k the controllers step first,
  from the plants' outputs at t_k (through the sensor links), then the plants step over
  [t_k, t_{k+1}] with the commands just computed: a digital controller with zero computation
  time, no artificial delay.
* **Jacobi** (:func:`jacobi`): every FMU steps from the values available at t_k; the plants
  use the commands of t_{k-1}, one interval of delay.

Each loop runs one block of communication points and appends one results row (in the plan's
column order) per step to a flat float array. The loops are the hot path of the whole product: they are
written flat, with every attribute looked up once per block, values moved between the flat
slot list and the FMUs' argument buffers by slices, and FMI functions called through ctypes
directly. What is rare (lossy or delayed links, queued commands, discarded steps, non-finite
outputs) leaves the loop through one test and is handled in ``cosim.exchange``.
"""

from __future__ import annotations

import ctypes

from fmpy.fmi1 import FMICallException

from .binding import Run, _check_finite, read, write
from .exchange import retry_discarded, send, sense, step_queued
from .plan import INTERVAL, TIME


def gauss_seidel(run: Run, times: list, signals: list, rows: list, clock, deadline: float) -> int:
    """Steps ``times[0] .. times[-2]`` (each over the interval to the next point), controllers
    then plants, a row per step appended to ``rows`` (a flat ``array('d')``); ``signals`` are
    the reference values sampled at those times (:meth:`Run.sample_signals`). Returns how many steps it made, fewer when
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
