"""Independent numerical references for the tests (numpy only): matrix exponential by
scaling and squaring of a Taylor series, and characteristic-polynomial helpers."""

from __future__ import annotations

import numpy as np


def expm(a: np.ndarray) -> np.ndarray:
    """exp(a) by scaling and squaring with a 30-term Taylor series (a reference, not fast)."""
    a = np.asarray(a, dtype=float)
    norm = np.linalg.norm(a, 1)
    s = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0 else 0
    x = a / 2.0 ** s
    result = np.eye(len(a))
    term = np.eye(len(a))
    for k in range(1, 31):
        term = term @ x / k
        result = result + term
    for _ in range(s):
        result = result @ result
    return result


def zoh(a: np.ndarray, b: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation (Phi, Gamma) of dx/dt = a x + b u over ``t``."""
    n, m = a.shape[0], b.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a * t
    big[:n, n:] = b * t
    e = expm(big)
    return e[:n, :n], e[:n, n:]


def desired_poly(mu, ts: float) -> np.ndarray:
    """Coefficients of prod(z - exp(mu_i ts))."""
    return np.poly(np.exp(np.asarray(mu, dtype=float) * ts))
