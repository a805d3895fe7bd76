"""Embedded Model Control of one DC motor, re-scheduled at every (irregular) sampling instant.

Per sampling instant t_k the controller (DESIGN.md §4):

1. takes the interval elapsed since its previous update, h = t_k - t_{k-1}, and nothing
   else about timing: it never knows how long the interval it is about to start will be;
2. propagates the internal model [omega_m, x_d1, x_d2] over h with the command it really
   applied (after saturation) and the noise estimate from the previous model error,
   x(k) = A(h) x(k-1) + B(h) u(k-1) + K(h) e_m(k-1),  K = G L placed at exp(mu_N h);
3. propagates the reference dynamics y_bar(k) = exp(mu_R h) y_bar(k-1) + (1 - exp(mu_R h)) r(k-1)
   and the integral of the tracking PI v(k) = v(k-1) + k_i(h) e_bar(k-1) (no wind-up: the
   integral is frozen while the command it would push further is saturated);
4. compares the new measurement with the model, e_m(k) = y(k) - omega_m(k) (zero when the
   measurement packet was lost: the model then runs open loop);
5. re-computes every gain for the coming interval from the continuous-time eigenvalues, with
   the elapsed interval h as the best causal estimate of it, and issues
   u = u_bar + u_trk - u_d,  u_bar = -k_R y_bar + n_R r,  u_trk = k_p e_bar + v,
   e_bar = y_bar - omega_m,  u_d = M x_d,  saturated at +/- the supply voltage.

With a fixed interval the closed loops of the noise estimator, of the reference dynamics and
of the PI on the tracking error have exactly the eigenvalues exp(mu Ts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import constants as c
from .discretize import (
    EULER,
    check_method,
    disturbance_gain,
    internal_model,
    observer_gain,
    reference_gains,
    tracking_pi_gains,
)
from .errors import (
    ModelError,
    ParameterError,
    TimingError,
    require_finite,
    require_interval,
    require_negative,
    require_positive,
)


@dataclass(frozen=True)
class EMCParams:
    """Design parameters of the EMC controller.

    tau_m_s: mechanical time constant of the internal model, s (a design value: it may differ
        from the plant's). k_v: back-EMF constant of the model, V/(rad/s).
    supply_v: command limit, V. mu_r, mu_k, mu_n: continuous-time eigenvalues (rad/s) of the
        reference dynamics (1), the tracking feedback (2) and the noise estimator (3).
    discretization: 'euler' (the paper) or 'exact' (zero-order hold).
    disturbance_rejection: subtract u_d = M x_d from the command.
    ts_initial_s: interval assumed for the gains of the very first command, s.
    """

    tau_m_s: float = c.TAU_M_S
    k_v: float = c.K_V
    supply_v: float = c.SUPPLY_V
    mu_r: float = c.MU_R
    mu_k: tuple[float, float] = c.MU_K
    mu_n: tuple[float, float, float] = c.MU_N
    discretization: str = EULER
    disturbance_rejection: bool = True
    ts_initial_s: float = 0.02

    def __post_init__(self) -> None:
        require_positive("tau_m", self.tau_m_s)
        require_positive("k_v", self.k_v)
        require_positive("supply_v", self.supply_v)
        require_negative("mu_R", self.mu_r)
        object.__setattr__(self, "mu_k", tuple(float(m) for m in self.mu_k))
        object.__setattr__(self, "mu_n", tuple(float(m) for m in self.mu_n))
        if len(self.mu_k) != 2:
            raise ParameterError(f"mu_K = {self.mu_k!r}: expected two eigenvalues")
        if len(self.mu_n) != 3:
            raise ParameterError(f"mu_N = {self.mu_n!r}: expected three eigenvalues")
        for i, m in enumerate(self.mu_k):
            require_negative(f"mu_K[{i}]", m)
        for i, m in enumerate(self.mu_n):
            require_negative(f"mu_N[{i}]", m)
        check_method(self.discretization)
        require_interval("ts_initial", self.ts_initial_s)


@dataclass
class _Gains:
    """Gains for one interval (see :func:`EMCController.gains`)."""

    model: object
    observer: tuple[float, float, float]
    k_r: float
    n_r: float
    k_p: float
    k_i: float
    m: tuple[float, float]


@dataclass
class EMCController:
    """EMC for one motor. Call :meth:`update` at every sampling instant; read the outputs
    (all in rad/s or V): ``u``, ``u_bar``, ``u_trk``, ``u_d``, ``y_m``, ``e_m``, ``y_bar``,
    ``x_d1`` (rad/s^2), ``x_d2`` (rad/s^3), ``w_bar`` (the noise estimate L e_m)."""

    params: EMCParams = field(default_factory=EMCParams)
    omega_m0: float = 0.0
    y_bar0: float = 0.0

    def __post_init__(self) -> None:
        self.omega_m0 = require_finite("omega_m0", self.omega_m0, ParameterError)
        self.y_bar0 = require_finite("y_bar0", self.y_bar0, ParameterError)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Return to the initial state (no sample seen yet)."""
        self.t_last: float | None = None
        self.omega_m = self.omega_m0
        self.x_d1 = 0.0
        self.x_d2 = 0.0
        self.y_bar = self.y_bar0
        self.v = 0.0            # integral part of u_trk, V
        self.r_last = 0.0
        self.e_bar = 0.0
        self.e_m = 0.0
        self.w_bar = (0.0, 0.0, 0.0)
        self.u = self.u_bar = self.u_trk = self.u_d = 0.0
        self.u_unsat = 0.0
        self.interval_s = self.params.ts_initial_s   # interval the current gains assume
        self.n_updates = 0
        self.n_lost = 0

    @property
    def y_m(self) -> float:
        """Model output omega_m, rad/s."""
        return self.omega_m

    @property
    def saturated(self) -> int:
        """+1 / -1 when the last command was clipped at +/- supply, else 0."""
        if self.u_unsat > self.params.supply_v:
            return 1
        if self.u_unsat < -self.params.supply_v:
            return -1
        return 0

    def gains(self, ts: float) -> _Gains:
        """Every gain the controller uses over an interval ``ts`` (s)."""
        p = self.params
        model = internal_model(ts, p.tau_m_s, p.k_v, p.discretization)
        k_r, n_r = reference_gains(model, p.mu_r)
        k_p, k_i = tracking_pi_gains(model, p.mu_k)
        return _Gains(model, observer_gain(model, p.mu_n), k_r, n_r, k_p, k_i, disturbance_gain(model))

    # ------------------------------------------------------------------ step
    def update(self, t_s: float, y: float, r: float, y_valid: bool = True) -> float:
        """Take the measurement ``y`` (rad/s) and reference ``r`` (rad/s) at time ``t_s`` (s)
        and return the command (V) to hold until the next update. ``y`` is ignored when
        ``y_valid`` is false (lost packet)."""
        t_s = require_finite("t", t_s, TimingError)
        r = require_finite("r", r)
        if y_valid:
            y = require_finite("y", y)
        p = self.params
        if self.t_last is None:
            g = self.gains(p.ts_initial_s)
        else:
            h = t_s - self.t_last
            if not h > 0.0:
                raise TimingError(
                    f"t = {t_s!r}: expected a time after the previous update at t = {self.t_last!r}"
                    f" (elapsed interval {h!r} s must be > 0)")
            g = self.gains(h)
            self._propagate(g)
        self.t_last = t_s
        self.interval_s = g.model.ts
        self.n_updates += 1

        if y_valid:
            self.e_m = y - self.omega_m
        else:
            self.e_m = 0.0
            self.n_lost += 1
        self.w_bar = tuple(k * self.e_m / g.model.ts for k in g.observer)
        self.r_last = r

        self.e_bar = self.y_bar - self.omega_m
        self.u_bar = -g.k_r * self.y_bar + g.n_r * r
        self.u_trk = g.k_p * self.e_bar + self.v
        self.u_d = (g.m[0] * self.x_d1 + g.m[1] * self.x_d2) if p.disturbance_rejection else 0.0
        self.u_unsat = self.u_bar + self.u_trk - self.u_d
        self.u = min(max(self.u_unsat, -p.supply_v), p.supply_v)
        return self.u

    def _propagate(self, g: _Gains) -> None:
        """Advance model, reference and integral over the elapsed interval of ``g``; refuse
        (changing nothing) if the internal model has diverged to non-finite values."""
        m = g.model
        k1, k2, k3 = g.observer
        e = self.e_m
        w, d1, d2 = self.omega_m, self.x_d1, self.x_d2
        omega_m = m.a * w + m.h1 * d1 + m.h2 * d2 + m.b * self.u + k1 * e
        x_d1 = d1 + m.ts * d2 + k2 * e
        x_d2 = d2 + k3 * e
        increment = g.k_i * self.e_bar
        v = self.v + increment
        if not all(math.isfinite(x) for x in (omega_m, x_d1, x_d2, v)):
            hint = ""
            if self.params.discretization == EULER and m.ts > 2.0 * self.params.tau_m_s:
                hint = (f"; forward Euler is unstable for intervals > 2 tau_m = {2 * self.params.tau_m_s:.4g} s:"
                        " use the exact discretisation or a larger design tau_m")
            raise ModelError(f"internal model diverged: omega_m = {omega_m!r}, x_d1 = {x_d1!r} after an"
                             f" interval of {m.ts!r} s{hint}")
        self.omega_m, self.x_d1, self.x_d2 = omega_m, x_d1, x_d2
        lam = 1.0 + math.expm1(self.params.mu_r * m.ts)
        self.y_bar = lam * self.y_bar + (1.0 - lam) * self.r_last
        winding = (self.saturated > 0 and increment > 0.0) or (self.saturated < 0 and increment < 0.0)
        if not winding:
            self.v = v
