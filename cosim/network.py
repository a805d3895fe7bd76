"""Network models of a link: packet loss (Bernoulli, Gilbert-Elliott, outage windows) and
delay (fixed or uniform random), each link with its own seeded random stream.

Semantics used by the master (DESIGN.md §6):

* sensor link (plant -> controller): a lost measurement reaches the controller as
  ``y_valid = false``; its value input keeps the last delivered measurement;
* actuator link (controller -> plant): a lost command never arrives, the actuator holds its last
  command; a delayed command arrives at t_k + delay and becomes a communication point inserted
  for the plant alone;
* the controller is event-driven: the sensor->controller delay of a sample adds to the delay of
  the command computed from it (the controller uses the sample's timestamp, so computing at
  arrival gives the same command).
"""

from __future__ import annotations

import numpy as np

from .scenario import DelaySpec, LinkSpec, LossSpec

_BLOCK = 1024


class _Uniforms:
    """Uniform(0, 1) draws from a seeded generator, one at a time (``u()``) or many at once
    (``u.take(n)``): either way the same stream, consumed in order."""

    def __init__(self, seed_sequence: np.random.SeedSequence):
        self._rng = np.random.default_rng(seed_sequence)
        self._buf = self._rng.random(_BLOCK).tolist()
        self._i = 0

    def __call__(self) -> float:
        if self._i == len(self._buf):
            self._buf = self._rng.random(_BLOCK).tolist()
            self._i = 0
        x = self._buf[self._i]
        self._i += 1
        return x

    def take(self, n: int) -> np.ndarray:
        """The next ``n`` draws."""
        held = self._buf[self._i:self._i + n]
        self._i += len(held)
        if len(held) == n:
            return np.array(held, dtype=float)
        return np.concatenate((np.array(held, dtype=float), self._rng.random(n - len(held))))


class Loss:
    """Packet loss of one link: ``lost(t)`` per packet sent at time ``t``."""

    def __init__(self, spec: LossSpec, seed: np.random.SeedSequence):
        self.spec = spec
        self._u = _Uniforms(seed)
        self.bad = False           # Gilbert-Elliott state
        self.n_sent = 0
        self.n_lost = 0

    @property
    def stationary_rate(self) -> float:
        """Long-run loss probability of the model (outage windows aside)."""
        s = self.spec
        if s.kind == "bernoulli":
            return s.p
        if s.kind == "gilbert_elliott":
            pi_bad = s.p_gb / (s.p_gb + s.p_bg)
            return pi_bad * s.loss_bad + (1.0 - pi_bad) * s.loss_good
        return 0.0

    def lost(self, t: float) -> bool:
        s = self.spec
        self.n_sent += 1
        if s.kind == "bernoulli":
            lost = self._u() < s.p
        elif s.kind == "gilbert_elliott":
            u_state, u_loss = self._u(), self._u()
            if self.bad:
                self.bad = not (u_state < s.p_bg)
            else:
                self.bad = u_state < s.p_gb
            lost = u_loss < (s.loss_bad if self.bad else s.loss_good)
        else:
            lost = False
        if not lost:
            for start, end in s.outages:
                if start <= t < end:
                    lost = True
                    break
        self.n_lost += lost
        return lost

    def draw(self, times: np.ndarray) -> np.ndarray:
        """Whether each of the packets sent at ``times`` (in order) is lost: the same draws
        and outcomes as :meth:`lost` called at each time, vectorised where the model allows."""
        s, n = self.spec, len(times)
        if s.kind == "bernoulli":
            lost = self._u.take(n) < s.p
        elif s.kind == "gilbert_elliott":
            u = self._u.take(2 * n)
            lost = np.zeros(n, dtype=bool)
            bad = self.bad
            for i, (u_state, u_loss) in enumerate(zip(u[0::2].tolist(), u[1::2].tolist())):
                bad = not (u_state < s.p_bg) if bad else u_state < s.p_gb
                lost[i] = u_loss < (s.loss_bad if bad else s.loss_good)
            self.bad = bad
        else:
            lost = np.zeros(n, dtype=bool)
        for start, end in s.outages:
            lost |= (times >= start) & (times < end)
        self.n_sent += n
        self.n_lost += int(lost.sum())
        return lost


class Delay:
    """Transmission delay of one link, s."""

    def __init__(self, spec: DelaySpec, seed: np.random.SeedSequence):
        self.spec = spec
        self._u = _Uniforms(seed)

    def __call__(self) -> float:
        s = self.spec
        if s.kind == "fixed":
            return s.value
        if s.kind == "uniform":
            return s.min + (s.max - s.min) * self._u()
        return 0.0

    def draw(self, n: int) -> np.ndarray:
        """The delays of the next ``n`` packets: the same values as ``n`` calls."""
        s = self.spec
        if s.kind == "fixed":
            return np.full(n, s.value)
        if s.kind == "uniform":
            return s.min + (s.max - s.min) * self._u.take(n)
        return np.zeros(n)


class Link:
    """One networked connection: its loss and delay processes."""

    def __init__(self, spec: LinkSpec, seed: np.random.SeedSequence):
        loss_seed, delay_seed = seed.spawn(2)
        self.spec = spec
        self.loss = Loss(spec.loss, loss_seed)
        self.delay = Delay(spec.delay, delay_seed)

    @property
    def ideal(self) -> bool:
        return self.spec.loss.kind == "none" and not self.spec.loss.outages \
            and self.spec.delay.kind == "none"


def has_delay(spec: LinkSpec) -> bool:
    d = spec.delay
    return (d.kind == "fixed" and d.value > 0) or (d.kind == "uniform" and d.max > 0)
