"""Discretisation of the EMC design model over one interval, and closed-form pole placement.

Continuous design model (DESIGN.md §4), state x = [omega_m, x_d1, x_d2]:

    d omega_m / dt = -omega_m / tau_m + V / (tau_m k_v) + x_d1
    d x_d1 / dt    = x_d2
    d x_d2 / dt    = 0                      y_m = omega_m

Over an interval Ts with the command V held (zero-order hold) the discrete model is

    x(k+1) = A x(k) + B V(k) + G w(k),   A = [[a, h1, h2], [0, 1, Ts], [0, 0, 1]],  B = [b, 0, 0]

with G = Ts I (the paper's convention) and

    forward Euler (the paper):  a = 1 - Ts/tau_m,   b = Ts/(tau_m k_v),     h1 = Ts,              h2 = 0
    exact (ZOH):                a = exp(-Ts/tau_m), b = (1 - a)/k_v,        h1 = tau_m (1 - a),   h2 = tau_m (Ts - tau_m (1 - a))

Every gain is placed in closed form from continuous-time eigenvalues mu (rad/s) through
lambda = exp(mu Ts); no matrix library is needed, so this module runs inside an FMU.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

from .errors import ParameterError, require_interval, require_negative, require_positive

EULER = "euler"
EXACT = "exact"
METHODS = (EULER, EXACT)


def one_minus_exp_neg(x: float) -> float:
    """1 - exp(-x), accurate for small x."""
    return -math.expm1(-x)


def exp_neg_minus_one_plus(x: float) -> float:
    """exp(-x) - 1 + x = x^2/2 - x^3/6 + ..., accurate for small x >= 0."""
    if x < 0.05:
        term, total = x * x / 2.0, 0.0
        for n in range(3, 14):
            total += term
            term *= -x / n
        return total
    return math.expm1(-x) + x


class InternalModel(NamedTuple):
    """Discrete internal model of one motor over one interval (see the module docstring).

    ts: interval, s.  a: speed pole, dimensionless.  b: command gain, (rad/s)/V.
    h1: gain of x_d1 on the speed, s.  h2: gain of x_d2 on the speed, s^2.
    """

    ts: float
    a: float
    b: float
    h1: float
    h2: float

    def state_matrix(self) -> list[list[float]]:
        """A, 3 x 3, rows of plain floats."""
        return [[self.a, self.h1, self.h2], [0.0, 1.0, self.ts], [0.0, 0.0, 1.0]]

    def input_vector(self) -> list[float]:
        """B, the column of the command V."""
        return [self.b, 0.0, 0.0]


def check_method(method: str) -> str:
    """Return ``method`` if it names a discretisation, else raise :class:`ParameterError`."""
    if method not in METHODS:
        raise ParameterError(f"discretization = {method!r}: expected one of {METHODS}")
    return method


def internal_model(ts: float, tau_m_s: float, k_v: float, method: str = EULER) -> InternalModel:
    """The discrete internal model over an interval ``ts`` (s) for design constants
    ``tau_m_s`` (s) and ``k_v`` (V/(rad/s)), by ``method`` ('euler' or 'exact')."""
    ts = require_interval("Ts", ts)
    tau = require_positive("tau_m", tau_m_s)
    k_v = require_positive("k_v", k_v)
    if method == EULER:
        return InternalModel(ts, 1.0 - ts / tau, ts / (tau * k_v), ts, 0.0)
    check_method(method)
    x = ts / tau
    one_minus_a = one_minus_exp_neg(x)
    return InternalModel(ts, math.exp(-x), one_minus_a / k_v, tau * one_minus_a,
                         tau * tau * exp_neg_minus_one_plus(x))


def _rho(mu: Sequence[float], ts: float, name: str) -> list[float]:
    """lambda_i - 1 = expm1(mu_i Ts), for each continuous-time eigenvalue (all must be < 0)."""
    return [math.expm1(require_negative(f"{name}[{i}]", m) * ts) for i, m in enumerate(mu)]


def observer_gain(model: InternalModel, mu_n: Sequence[float]) -> tuple[float, float, float]:
    """K = G L such that A - K C has the eigenvalues exp(mu_n Ts), C = [1, 0, 0].

    det(zI - (A - K C)) = (z - a + k1)(z - 1)^2 + k2 h1 (z - 1) + k3 (h1 Ts + h2 (z - 1));
    written in w = z - 1 and matched with prod(w - rho_i), rho_i = exp(mu_i Ts) - 1.
    """
    if len(mu_n) != 3:
        raise ParameterError(f"mu_N = {tuple(mu_n)!r}: expected three eigenvalues")
    r1, r2, r3 = _rho(mu_n, model.ts, "mu_N")
    s1 = r1 + r2 + r3
    s2 = r1 * r2 + r1 * r3 + r2 * r3
    s3 = r1 * r2 * r3
    k1 = model.a - 1.0 - s1
    k3 = -s3 / (model.h1 * model.ts)
    k2 = (s2 - k3 * model.h2) / model.h1
    return k1, k2, k3


def noise_gain(model: InternalModel, mu_n: Sequence[float]) -> tuple[float, float, float]:
    """L of the paper, w = L e_m, with G = Ts I: L = K / Ts (units 1/s, 1/s^2, 1/s^3)."""
    return tuple(k / model.ts for k in observer_gain(model, mu_n))  # type: ignore[return-value]


def reference_gains(model: InternalModel, mu_r: float) -> tuple[float, float]:
    """(k_R, n_R): A_R = a - b k_R = exp(mu_R Ts) and unit static gain of the reference dynamics."""
    rho = _rho((mu_r,), model.ts, "mu_R")[0]
    lam = 1.0 + rho
    return (model.a - lam) / model.b, -rho / model.b


def tracking_pi_gains(model: InternalModel, mu_k: Sequence[float]) -> tuple[float, float]:
    """(k_p, k_i) of the PI on the tracking error.

    Loop: e(k+1) = a e - b u_trk, u_trk = k_p e + v, v(k+1) = v + k_i e, i.e.
    [[a - b k_p, -b], [k_i, 1]], characteristic z^2 - (1 + a - b k_p) z + a - b k_p + b k_i,
    matched with (z - lambda_1)(z - lambda_2).
    """
    if len(mu_k) != 2:
        raise ParameterError(f"mu_K = {tuple(mu_k)!r}: expected two eigenvalues")
    r1, r2 = _rho(mu_k, model.ts, "mu_K")
    # 1 + a - l1 - l2 = a - 1 - r1 - r2 ; (1 - l1)(1 - l2) = r1 r2
    return (model.a - 1.0 - r1 - r2) / model.b, r1 * r2 / model.b


def disturbance_gain(model: InternalModel) -> tuple[float, float]:
    """M = H_c / B_c: u_d = M x_d cancels the disturbance, which enters with the command."""
    return model.h1 / model.b, model.h2 / model.b


def first_order_pole(mu: float, ts: float) -> float:
    """exp(mu Ts): the discrete pole of a continuous first-order system over ``ts``."""
    return math.exp(require_negative("mu", mu) * require_interval("Ts", ts))
