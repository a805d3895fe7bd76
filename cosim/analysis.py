"""Linear analysis of the EMC loops (numpy) and post-processing of robot runs.

* :func:`designed_eigenvalues` -- lambda = exp(mu Ts) of Table I;
* :func:`controller_eigenvalues` -- the eigenvalues of the closed-loop matrices built from the
  gains the controller itself computes for an interval (noise estimator A - K C, reference
  dynamics a - b k_R, PI on the tracking error);
* :func:`loop_matrix` -- the whole loop at a fixed interval: a first-order plant (exact), the
  internal model, the noise estimator and the control law (DESIGN.md §4's spectral table);
* :func:`reference_pose` / :func:`pose_errors` -- where a robot tracking its wheel-speed
  references exactly would be, and how far the co-simulated robot is from it.
"""

from __future__ import annotations

import math

import numpy as np

from emc_fmu import EMCController, EMCParams
from emc_fmu import constants as c
from emc_fmu.discretize import (
    disturbance_gain,
    internal_model,
    observer_gain,
    tracking_pi_gains,
)


def designed_eigenvalues(ts, mu_r=c.MU_R, mu_k=c.MU_K, mu_n=c.MU_N) -> dict[str, np.ndarray]:
    """exp(mu Ts) for every Ts in ``ts``: arrays of shape (len(ts), n) per sub-loop."""
    ts = np.atleast_1d(np.asarray(ts, dtype=float))
    return {"reference": np.exp(np.outer(ts, [mu_r])), "tracking": np.exp(np.outer(ts, mu_k)),
            "noise estimator": np.exp(np.outer(ts, mu_n))}


def controller_eigenvalues(ts: float, params: EMCParams = EMCParams()) -> dict[str, np.ndarray]:
    """Closed-loop eigenvalues from the gains :class:`EMCController` computes for ``ts``."""
    g = EMCController(params).gains(ts)
    m = g.model
    a = np.array(m.state_matrix())
    noise = a - np.outer(g.observer, [1.0, 0.0, 0.0])
    tracking = np.array([[m.a - m.b * g.k_p, -m.b], [g.k_i, 1.0]])
    return {"reference": np.array([m.a - m.b * g.k_r]), "tracking": np.linalg.eigvals(tracking),
            "noise estimator": np.linalg.eigvals(noise)}


def loop_matrix(ts: float, method: str, tau_design: float, tau_plant: float = c.TAU_M_S,
                k_v: float = c.K_V) -> np.ndarray:
    """Whole loop with r = 0 at a fixed interval; states [omega_plant, omega_m, x_d1, x_d2, v]."""
    m = internal_model(ts, tau_design, k_v, method)
    k = np.array(observer_gain(m, c.MU_N))
    k_p, k_i = tracking_pi_gains(m, c.MU_K)
    m1, m2 = disturbance_gain(m)
    a_p = math.exp(-ts / tau_plant)
    b_p = (1 - a_p) / k_v
    u = np.array([0.0, -k_p, -m1, -m2, 1.0])          # u = k_p (0 - omega_m) + v - M x_d
    f = np.zeros((5, 5))
    f[0, 0] = a_p
    f[0] += b_p * u
    f[1:4, 1:4] = m.state_matrix()
    f[1:4] += np.outer(m.input_vector(), u)
    f[1:4, 0] += k
    f[1:4, 1] -= k
    f[4, 4] = 1.0
    f[4, 1] -= k_i                                     # v += k_i e_bar, e_bar = -omega_m
    return f


def spectral_radius(ts: float, method: str, tau_design: float, **kw) -> float:
    return float(max(abs(np.linalg.eigvals(loop_matrix(ts, method, tau_design, **kw)))))


def stability_limit(method: str, tau_design: float, lo: float = 0.001, hi: float = 1.0) -> float | None:
    """Smallest fixed interval at which the whole loop becomes unstable (None if none in
    [lo, hi]): scanned, then bisected."""
    grid = np.linspace(lo, hi, 400)
    rho = [spectral_radius(t, method, tau_design) for t in grid]
    idx = next((i for i, r in enumerate(rho) if r >= 1.0), None)
    if idx is None:
        return None
    if idx == 0:
        return lo
    a, b = grid[idx - 1], grid[idx]
    for _ in range(50):
        mid = 0.5 * (a + b)
        if spectral_radius(mid, method, tau_design) >= 1.0:
            b = mid
        else:
            a = mid
    return float(b)


def reference_pose(t, h, w_left, w_right, wheel_radius: float, track: float):
    """Pose of a robot whose wheels follow the sampled references ``w_left``, ``w_right``
    (rad/s, at the communication points ``t`` with intervals ``h``) exactly: wheel angles by
    the trapezoid rule, constant-curvature arcs in between. Returns x, y, theta at each t."""
    t, h = np.asarray(t), np.asarray(h)
    wl, wr = np.asarray(w_left), np.asarray(w_right)
    nxt_l = np.append(wl[1:], wl[-1])
    nxt_r = np.append(wr[1:], wr[-1])
    dphi_l = 0.5 * (wl + nxt_l) * h
    dphi_r = 0.5 * (wr + nxt_r) * h
    x = np.zeros(len(t))
    y = np.zeros(len(t))
    th = np.zeros(len(t))
    for k in range(len(t) - 1):
        ds = 0.5 * wheel_radius * (dphi_r[k] + dphi_l[k])
        dpsi = wheel_radius * (dphi_r[k] - dphi_l[k]) / track
        half = 0.5 * dpsi
        chord = ds * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
        x[k + 1] = x[k] + chord * math.cos(th[k] + half)
        y[k + 1] = y[k] + chord * math.sin(th[k] + half)
        th[k + 1] = th[k] + dpsi
    return x, y, th


def pose_errors(results: dict, refs: tuple[str, str], wheel_radius: float, track: float,
                pose: tuple[str, str, str] = ("robot.x", "robot.y", "robot.theta")) -> dict:
    """RMS and final position error (m) and final heading error (rad) of a robot run against
    :func:`reference_pose` of its wheel-speed references ``refs`` (left, right columns)."""
    xr, yr, thr = reference_pose(results["time"], results["interval"], results[refs[0]],
                                 results[refs[1]], wheel_radius, track)
    dx = results[pose[0]] - xr
    dy = results[pose[1]] - yr
    dist = np.hypot(dx, dy)
    return {"pose_rms_m": float(np.sqrt(np.mean(dist ** 2))), "pose_final_m": float(dist[-1]),
            "heading_final_rad": float(abs(results[pose[2]][-1] - thr[-1])),
            "reference": (xr, yr, thr)}
