"""PI baseline controller with fixed gains, integrating over the real elapsed interval.

At each sampling instant t_k (time from the caller, never from a wall clock):

    e(k)   = r(k) - y(k)
    I(k)   = I(k-1) + K_i h e(k),   h = t_k - t_{k-1}  (the interval really elapsed)
    u(k)   = sat(K_p e(k) + I(k))

Anti-windup by conditional integration: the integral is not advanced when that would push a
command already beyond the supply limit further out, and it never exceeds the limit itself.
A lost measurement (``y_valid`` false) is replaced by the last one received, which is what a
networked PI sees.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from . import constants as c
from .errors import TimingError, require_finite, require_non_negative, require_positive


@dataclass(frozen=True)
class PIParams:
    """kp: proportional gain, V/(rad/s). ki: integral gain, V/rad. supply_v: command limit, V."""

    kp: float = c.PI_KP
    ki: float = c.PI_KI
    supply_v: float = c.SUPPLY_V

    def __post_init__(self) -> None:
        require_non_negative("Kp", self.kp)
        require_non_negative("Ki", self.ki)
        require_positive("supply_v", self.supply_v)


@dataclass
class PIController:
    """PI on e = r - y. Outputs ``u`` (V, saturated), ``u_trk`` (V, the PI action before
    saturation), ``u_p``, ``u_i`` (V) and ``e`` (rad/s)."""

    params: PIParams = field(default_factory=PIParams)

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Return to the initial state (no sample seen yet)."""
        self.t_last: float | None = None
        self.y_last = 0.0
        self.e = 0.0
        self.u_p = self.u_i = 0.0
        self.u_trk = self.u = 0.0
        self.n_updates = 0
        self.n_lost = 0

    def update(self, t_s: float, y: float, r: float, y_valid: bool = True) -> float:
        """Return the command (V) for measurement ``y`` and setpoint ``r`` (rad/s) at ``t_s`` (s)."""
        t_s = require_finite("t", t_s, TimingError)
        r = require_finite("r", r)
        if y_valid:
            y = require_finite("y", y)
        if self.t_last is not None and not t_s - self.t_last > 0.0:
            raise TimingError(          # before any change: a refused update changes nothing
                f"t = {t_s!r}: expected a time after the previous update at t = {self.t_last!r}"
                f" (elapsed interval {t_s - self.t_last!r} s must be > 0)")
        if y_valid:
            self.y_last = y
        else:
            self.n_lost += 1
        p = self.params
        e = r - self.y_last
        if self.t_last is not None:
            h = t_s - self.t_last
            candidate = self.u_i + p.ki * h * e
            candidate = min(max(candidate, -p.supply_v), p.supply_v)
            u_candidate = p.kp * e + candidate
            pushing_out = (u_candidate > p.supply_v and candidate > self.u_i) or (
                u_candidate < -p.supply_v and candidate < self.u_i)
            if not pushing_out:
                self.u_i = candidate
        self.t_last = t_s
        self.n_updates += 1
        self.e = e
        self.u_p = p.kp * e
        self.u_trk = self.u_p + self.u_i
        self.u = min(max(self.u_trk, -p.supply_v), p.supply_v)
        return self.u

