"""Differential-drive robot: two DC motors (one per wheel, parameters per side) and unicycle
kinematics.

    v        = r (ω_R + ω_L) / 2                 linear speed, m/s
    yaw_rate = r (ω_R - ω_L) / track             angular speed, rad/s
    dx/dt = v cos θ,  dy/dt = v sin θ,  dθ/dt = yaw_rate

The motors are exact over any interval (see :mod:`.motor`). The heading is exact too: it
follows from the wheel angles, Δθ = r (Δφ_R - Δφ_L) / track. The position is integrated over
sub-steps of at most ``substep_s`` with the exact wheel-angle increments and the constant-
curvature arc of each sub-step (error O(substep²) per unit time in the curvature rate).

Default geometry (not in the paper, typical of a small laboratory robot): wheel radius
3.3 cm, track 16 cm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import constants as c
from .errors import ParameterError, require_finite, require_interval, require_positive
from .motor import DCMotor, MotorParams


def _sinc(x: float) -> float:
    """sin(x)/x, accurate near 0."""
    if abs(x) < 1e-4:
        return 1.0 - x * x / 6.0
    return math.sin(x) / x


@dataclass(frozen=True)
class RobotParams:
    """wheel_radius_m: wheel radius, m. track_m: distance between the wheel contact points, m.
    left, right: motor parameters per side. substep_s: longest kinematics sub-step, s."""

    wheel_radius_m: float = c.WHEEL_RADIUS_M
    track_m: float = c.TRACK_M
    left: MotorParams = field(default_factory=lambda: MotorParams(seed=1))
    right: MotorParams = field(default_factory=lambda: MotorParams(seed=2))
    substep_s: float = 0.001

    def __post_init__(self) -> None:
        require_positive("wheel_radius", self.wheel_radius_m)
        require_positive("track", self.track_m)
        require_positive("substep", self.substep_s)
        for side in ("left", "right"):
            if not isinstance(getattr(self, side), MotorParams):
                raise ParameterError(f"{side} = {getattr(self, side)!r}: expected MotorParams")


@dataclass
class DiffDriveRobot:
    """The robot plant. :meth:`step` advances it; outputs: ``x``, ``y`` (m), ``theta`` (rad),
    ``v`` (m/s), ``yaw_rate`` (rad/s) and per wheel ``omega_left``, ``omega_right`` and their
    encoder measurements ``omega_left_meas``, ``omega_right_meas`` (rad/s)."""

    params: RobotParams = field(default_factory=RobotParams)
    x0: float = 0.0
    y0: float = 0.0
    theta0: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x0", "y0", "theta0"):
            setattr(self, name, require_finite(name, getattr(self, name), ParameterError))
        self.left = DCMotor(self.params.left)
        self.right = DCMotor(self.params.right)
        self.reset()

    def reset(self) -> None:
        """Return to the initial pose, both wheels at rest."""
        self.left.reset()
        self.right.reset()
        self.x, self.y, self.theta = self.x0, self.y0, self.theta0
        self.time_s = 0.0

    @property
    def omega_left(self) -> float:
        return self.left.omega

    @property
    def omega_right(self) -> float:
        return self.right.omega

    @property
    def omega_left_meas(self) -> float:
        return self.left.omega_meas

    @property
    def omega_right_meas(self) -> float:
        return self.right.omega_meas

    @property
    def v(self) -> float:
        return self.params.wheel_radius_m * 0.5 * (self.right.omega + self.left.omega)

    @property
    def yaw_rate(self) -> float:
        return self.params.wheel_radius_m * (self.right.omega - self.left.omega) / self.params.track_m

    def step(self, h: float, v_left: float, v_right: float, load_left: float = 0.0,
             load_right: float = 0.0, *, sample: bool = True) -> None:
        """Advance by ``h`` seconds with the wheel voltages (V) and load torques (N m) held;
        read both encoders at the end when ``sample`` is true."""
        h = require_interval("h", h)
        for name, value in (("V_left", v_left), ("V_right", v_right),
                            ("load_left", load_left), ("load_right", load_right)):
            require_finite(name, value)
        r, track = self.params.wheel_radius_m, self.params.track_m
        n = max(1, math.ceil(h / self.params.substep_s - 1e-9))
        dt = h / n
        for k in range(n):
            last = k == n - 1
            phi_l, phi_r = self.left.theta, self.right.theta
            self.left.step(dt, v_left, load_left, sample=sample and last)
            self.right.step(dt, v_right, load_right, sample=sample and last)
            ds = 0.5 * r * ((self.right.theta - phi_r) + (self.left.theta - phi_l))
            dpsi = r * ((self.right.theta - phi_r) - (self.left.theta - phi_l)) / track
            chord = ds * _sinc(0.5 * dpsi)
            mid = self.theta + 0.5 * dpsi
            self.x += chord * math.cos(mid)
            self.y += chord * math.sin(mid)
            self.theta += dpsi
        self.time_s += h
