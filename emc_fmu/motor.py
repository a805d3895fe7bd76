"""DC motor (armature + mechanics) with supply saturation, optional Coulomb friction and load
torque, and a quadrature encoder; exact over any interval with the voltage held (ZOH).

Model (SI units, speed at the wheel shaft):

    J dω/dt = k_v i - T_load - T_c sign(ω)          (mechanics)
    L di/dt = V - R i - k_v ω                        (armature)

with R = τm k_v² / J and L = τa R, so that without friction and load
τm τa ω'' + τm ω' + ω = V / k_v: the second-order motor of the paper's Eq. (4).

For constant V and torque the motion is linear and is integrated in closed form (matrix
exponential of the 2 x 2 system, also the angle). With Coulomb friction the motion is piecewise
linear; the instants where ω crosses zero are located exactly (bisection on monotone pieces
whose ends are known in closed form) and the stiction phase (ω = 0 while |k_v i - T_load| <= T_c)
is followed until break-away, also in closed form. So stepping over one interval h or over many
intervals summing to h gives the same motion, for h from microseconds to seconds.

The encoder counts floor(θ / (2π / counts_per_rev)); the measured speed is the count difference
since the previous sample divided by the time between them (resolution 2π / (N · h)), plus
optional Gaussian noise from a seeded generator.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from . import constants as c
from .errors import (
    ModelError,
    ParameterError,
    require_finite,
    require_interval,
    require_non_negative,
    require_positive,
)

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class MotorParams:
    """tau_m_s, tau_a_s: mechanical and armature time constants, s. k_v: back-EMF (= torque)
    constant, V/(rad/s). inertia_kgm2: inertia at the shaft, kg m². supply_v: voltage limit, V.
    coulomb_nm: Coulomb friction torque, N m (0: none). counts_per_rev: encoder counts per
    revolution. noise_std_rad_s: standard deviation of the speed-measurement noise, rad/s.
    seed: seed of the noise generator."""

    tau_m_s: float = c.TAU_M_S
    tau_a_s: float = c.TAU_A_S
    k_v: float = c.K_V
    inertia_kgm2: float = c.INERTIA_KGM2
    supply_v: float = c.SUPPLY_V
    coulomb_nm: float = 0.0
    counts_per_rev: int = c.ENCODER_COUNTS_PER_REV
    noise_std_rad_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        require_positive("tau_m", self.tau_m_s)
        require_positive("tau_a", self.tau_a_s)
        require_positive("k_v", self.k_v)
        require_positive("inertia", self.inertia_kgm2)
        require_positive("supply_v", self.supply_v)
        require_non_negative("coulomb_friction", self.coulomb_nm)
        require_non_negative("noise_std", self.noise_std_rad_s)
        if isinstance(self.counts_per_rev, bool) or not isinstance(self.counts_per_rev, int) \
                or self.counts_per_rev < 1:
            raise ParameterError(f"counts_per_rev = {self.counts_per_rev!r}: expected an integer >= 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ParameterError(f"seed = {self.seed!r}: expected an integer")

    @property
    def resistance_ohm(self) -> float:
        """Armature resistance R = τm k_v² / J, Ω."""
        return self.tau_m_s * self.k_v ** 2 / self.inertia_kgm2

    @property
    def inductance_h(self) -> float:
        """Armature inductance L = τa R, H."""
        return self.tau_a_s * self.resistance_ohm

    @property
    def encoder_step_rad(self) -> float:
        """Angle of one encoder count, rad."""
        return TWO_PI / self.counts_per_rev


class _LinearFlow:
    """Closed-form flow of the linear motor, state (ω, i), for constant V and torque Tq.

    A = [[0, k_v/J], [-k_v/L, -R/L]];  exp(A t) = E0(t) I + E1(t) (A - σ I), σ = tr A / 2,
    E0 = e^{σt} cosh(δt), E1 = e^{σt} sinh(δt)/δ, δ² = σ² - det A (cos/sin when δ² < 0).
    """

    def __init__(self, p: MotorParams) -> None:
        self.k_v = p.k_v
        self.r = p.resistance_ohm
        self.a12 = p.k_v / p.inertia_kgm2
        self.a21 = -p.k_v / p.inductance_h
        self.a22 = -self.r / p.inductance_h
        self.sigma = 0.5 * self.a22
        self.det = -self.a12 * self.a21
        self.delta2 = self.sigma ** 2 - self.det
        self.delta = math.sqrt(abs(self.delta2))

    def e01(self, t: float) -> tuple[float, float]:
        s, dl = self.sigma, self.delta
        if self.delta2 > 0.0:
            ep, em = math.exp((s + dl) * t), math.exp((s - dl) * t)
            x = 2.0 * dl * t
            e1 = em * math.expm1(x) / (2.0 * dl) if x < 1.0 else (ep - em) / (2.0 * dl)
            return 0.5 * (ep + em), e1
        es = math.exp(s * t)
        if self.delta2 < 0.0:
            return es * math.cos(dl * t), es * math.sin(dl * t) / dl
        return es, t * es

    def equilibrium(self, v: float, tq: float) -> tuple[float, float]:
        i_eq = tq / self.k_v
        return (v - self.r * i_eq) / self.k_v, i_eq

    def flow(self, t: float, omega: float, current: float, v: float, tq: float):
        """(ω, i, Δθ) after ``t`` seconds from (ω, i)."""
        w_eq, i_eq = self.equilibrium(v, tq)
        d0, d1 = omega - w_eq, current - i_eq
        e0, e1 = self.e01(t)
        m0 = -self.sigma * d0 + self.a12 * d1
        m1 = self.a21 * d0 + (self.a22 - self.sigma) * d1
        f0 = (e0 - 1.0) * d0 + e1 * m0          # (Φ - I) d
        f1 = (e0 - 1.0) * d1 + e1 * m1
        dtheta = w_eq * t + (self.a22 * f0 - self.a12 * f1) / self.det
        return w_eq + d0 + f0, i_eq + d1 + f1, dtheta

    def speed(self, t: float, omega: float, current: float, v: float, tq: float) -> float:
        w_eq, i_eq = self.equilibrium(v, tq)
        d0, d1 = omega - w_eq, current - i_eq
        e0, e1 = self.e01(t)
        return w_eq + e0 * d0 + e1 * (-self.sigma * d0 + self.a12 * d1)

    def speed_extrema(self, horizon: float, omega: float, current: float, v: float, tq: float):
        """Times in (0, horizon) where dω/dt = 0: ω is monotone between them."""
        w_eq, i_eq = self.equilibrium(v, tq)
        d0, d1 = omega - w_eq, current - i_eq
        g0 = self.a12 * d1                                   # (A d)_0
        g1 = self.a21 * d0 + self.a22 * d1                   # (A d)_1
        p, q = g0, -self.sigma * g0 + self.a12 * g1          # dω/dt = E0 p + E1 q
        roots: list[float] = []
        if self.delta2 > 0.0:
            alpha, beta = p + q / self.delta, p - q / self.delta
            if alpha != 0.0 and -beta / alpha > 1.0:
                roots.append(math.log(-beta / alpha) / (2.0 * self.delta))
        elif self.delta2 < 0.0:
            nu = self.delta
            x = (math.atan2(q / nu, p) + 0.5 * math.pi) % math.pi
            while x / nu < horizon and len(roots) < 100000:
                if x > 0.0:
                    roots.append(x / nu)
                x += math.pi
        elif q != 0.0 and -p / q > 0.0:
            roots.append(-p / q)
        return [r for r in roots if 0.0 < r < horizon]


class Encoder:
    """Incremental encoder read at sampling instants (counts, measured speed)."""

    def __init__(self, p: MotorParams, theta: float = 0.0) -> None:
        self.step_rad = p.encoder_step_rad
        self.noise_std = p.noise_std_rad_s
        self.rng = random.Random(p.seed)
        self.counts_last = self.count(theta)
        self.elapsed_s = 0.0
        self.omega_meas = 0.0

    def count(self, theta: float) -> int:
        """Encoder count for shaft angle ``theta`` (rad)."""
        return math.floor(theta / self.step_rad)

    def sample(self, theta: float) -> float:
        """Read the encoder: speed from the counts since the previous read, rad/s."""
        n = self.count(theta)
        if self.elapsed_s > 0.0:
            self.omega_meas = (n - self.counts_last) * self.step_rad / self.elapsed_s
            if self.noise_std > 0.0:
                self.omega_meas += self.rng.gauss(0.0, self.noise_std)
        self.counts_last = n
        self.elapsed_s = 0.0
        return self.omega_meas


@dataclass
class DCMotor:
    """The motor plant. :meth:`step` advances it; outputs are the attributes ``omega`` (rad/s,
    true speed), ``omega_meas`` (rad/s, encoder), ``theta`` (rad), ``current`` (A),
    ``counts`` and ``voltage`` (V, applied after saturation)."""

    params: MotorParams = field(default_factory=MotorParams)
    omega0: float = 0.0
    theta0: float = 0.0

    MAX_SEGMENTS = 10000

    def __post_init__(self) -> None:
        self.omega0 = require_finite("omega0", self.omega0, ParameterError)
        self.theta0 = require_finite("theta0", self.theta0, ParameterError)
        self._flow = _LinearFlow(self.params)
        self.reset()

    def reset(self) -> None:
        """Return to the initial state: at rest (or ``omega0``), no current, encoder re-armed."""
        self.omega = self.omega0
        self.current = 0.0
        self.theta = self.theta0
        self.voltage = 0.0
        self.time_s = 0.0
        self.encoder = Encoder(self.params, self.theta)

    @property
    def omega_meas(self) -> float:
        return self.encoder.omega_meas

    @property
    def counts(self) -> int:
        return self.encoder.count(self.theta)

    def step(self, h: float, voltage: float, load_torque: float = 0.0, *, sample: bool = True) -> None:
        """Advance by ``h`` seconds with ``voltage`` (V, clipped to the supply) and
        ``load_torque`` (N m, opposing positive speed) held; read the encoder at the end of the
        interval when ``sample`` is true."""
        h = require_interval("h", h)
        v = require_finite("V", voltage)
        tq = require_finite("load_torque", load_torque)
        limit = self.params.supply_v
        v = min(max(v, -limit), limit)
        self.voltage = v
        if self.params.coulomb_nm > 0.0:
            self._advance_with_friction(h, v, tq)
        else:
            self._advance(h, v, tq)
        self.time_s += h
        self.encoder.elapsed_s += h
        if sample:
            self.encoder.sample(self.theta)

    def _advance(self, t: float, v: float, tq: float) -> None:
        self.omega, self.current, dtheta = self._flow.flow(t, self.omega, self.current, v, tq)
        self.theta += dtheta

    # ----------------------------------------------------------- Coulomb friction
    def _advance_with_friction(self, h: float, v: float, t_load: float) -> None:
        tc = self.params.coulomb_nm
        k_v = self.params.k_v
        remaining = h
        forced_sign = 0
        for _ in range(self.MAX_SEGMENTS):
            if remaining <= 0.0:
                return
            if self.omega == 0.0 and forced_sign == 0:
                net = k_v * self.current - t_load
                if abs(net) <= tc:
                    t_break = self._stuck(remaining, v, t_load)
                    if t_break is None:
                        return
                    remaining -= t_break
                    forced_sign = 1 if k_v * self.current - t_load > 0.0 else -1
                    continue
                forced_sign = 1 if net > 0.0 else -1
            sign = forced_sign or (1 if self.omega > 0.0 else -1)
            forced_sign = 0
            tq = t_load + sign * tc
            t_zero = self._first_zero(remaining, v, tq, sign)
            if t_zero is None:
                self._advance(remaining, v, tq)
                return
            self._advance(t_zero, v, tq)
            self.omega = 0.0
            remaining -= t_zero
        raise ModelError(f"Coulomb friction: more than {self.MAX_SEGMENTS} stick/slip events in one"
                         f" step of {h!r} s at t = {self.time_s!r} s")

    def _stuck(self, remaining: float, v: float, t_load: float) -> float | None:
        """Hold ω = 0 while the current builds up; return the break-away time if it comes
        before ``remaining`` elapses (state advanced to it), else advance all and return None."""
        p = self.params
        tau_a = p.tau_a_s
        i_inf = v / p.resistance_ohm
        i0 = self.current
        net_inf = p.k_v * i_inf - t_load
        t_break = None
        if abs(net_inf) > p.coulomb_nm and i0 != i_inf:
            target = (t_load + math.copysign(p.coulomb_nm, net_inf)) / p.k_v
            ratio = (target - i_inf) / (i0 - i_inf)
            if 0.0 < ratio <= 1.0:
                t_break = -tau_a * math.log(ratio)
        dt = remaining if t_break is None or t_break >= remaining else t_break
        self.current = i_inf + (i0 - i_inf) * math.exp(-dt / tau_a)
        return None if dt == remaining else dt

    def _first_zero(self, horizon: float, v: float, tq: float, sign: int) -> float | None:
        """First time in (0, horizon] where sign * ω falls to 0 under torque ``tq``."""
        flow, w, i = self._flow, self.omega, self.current
        ends = flow.speed_extrema(horizon, w, i, v, tq) + [horizon]
        lo = 0.0
        for hi in ends:
            if sign * flow.speed(hi, w, i, v, tq) <= 0.0:
                for _ in range(200):
                    mid = 0.5 * (lo + hi)
                    if mid <= lo or mid >= hi:
                        break
                    if sign * flow.speed(mid, w, i, v, tq) <= 0.0:
                        hi = mid
                    else:
                        lo = mid
                return hi
            lo = hi
        return None
