"""The closed loop of the plain models, without any FMU: the oracle the master is checked
against, and the quickest way to try a design.

Ordering is Gauss-Seidel, as in the master's default: at each communication point t_k the
controller reads the plant's measurement at t_k and issues its command, then the plant is
advanced to t_{k+1} with that command held.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

CONTROLLER_SIGNALS = ("u", "u_bar", "u_trk", "u_d", "y_m", "e_m", "y_bar", "x_d1", "x_d2")


def closed_loop(controller, plant, times: Sequence[float], reference: Callable[[float], float], *,
                load_torque: Callable[[float], float] | None = None,
                measurement_valid: Sequence[bool] | None = None) -> dict[str, np.ndarray]:
    """Run ``controller`` (EMC or PI: ``update(t, y, r, y_valid)``) on a motor ``plant``
    (``step(h, V, load)``) over the communication points ``times``.

    Returns arrays, one entry per interval [t_k, t_{k+1}): ``t``, ``h``, ``r``, ``y`` (measured
    speed the controller received), ``omega`` (true speed at t_k), ``valid`` and every
    controller signal of :data:`CONTROLLER_SIGNALS` it has.
    """
    times = np.asarray(times, dtype=float)
    n = len(times) - 1
    signals = [s for s in CONTROLLER_SIGNALS if hasattr(controller, s)]
    out = {k: np.empty(n) for k in ("t", "h", "r", "y", "omega", *signals)}
    out["valid"] = np.ones(n, dtype=bool)
    for k in range(n):
        t = float(times[k])
        h = float(times[k + 1]) - t
        valid = True if measurement_valid is None else bool(measurement_valid[k])
        y = plant.omega_meas
        r = reference(t)
        u = controller.update(t, y, r, valid)
        out["t"][k], out["h"][k], out["r"][k], out["y"][k] = t, h, r, y
        out["omega"][k], out["valid"][k] = plant.omega, valid
        for s in signals:
            out[s][k] = getattr(controller, s)
        plant.step(h, u, 0.0 if load_torque is None else load_torque(t))
    return out
