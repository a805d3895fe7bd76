"""Reference signals: piecewise-constant set-points and their first-order trajectory."""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from typing import Callable


class ReferenceError(ValueError):
    """A reference signal is given values it cannot use."""


@dataclass(frozen=True)
class StepReference:
    """r(t) = value of the last step whose start time is <= t (rad/s); 0 before the first.

    ``steps`` is a sequence of (start time s, value) pairs with increasing start times.
    """

    steps: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        steps = tuple((float(t), float(v)) for t, v in self.steps)
        if not steps:
            raise ReferenceError("reference.steps = []: expected at least one (time, value) pair")
        for i, (t, v) in enumerate(steps):
            if not (math.isfinite(t) and math.isfinite(v)):
                raise ReferenceError(f"reference.steps[{i}] = {(t, v)!r}: expected finite numbers")
            if i and t <= steps[i - 1][0]:
                raise ReferenceError(
                    f"reference.steps[{i}] time {t!r} s: expected > the previous {steps[i - 1][0]!r} s")
        object.__setattr__(self, "steps", steps)
        object.__setattr__(self, "_times", [t for t, _ in steps])

    def __call__(self, t: float) -> float:
        i = bisect_right(self._times, t)  # type: ignore[attr-defined]
        return self.steps[i - 1][1] if i else 0.0


PAPER_PROFILE = StepReference(((0.0, 6.0), (5.0, -4.0)))
"""+6 rad/s then -4 rad/s (DESIGN.md §2), five seconds each."""


# ----------------------------------------------------------------- signals of a scenario
class FirstOrder:
    """A set-point filtered by dy/dt = mu (y - r), r held between communication points: the
    trajectory EMC's reference dynamics generate (so a PI given it tracks the same y_bar)."""

    def __init__(self, reference, mu: float, y0: float = 0.0):
        self.reference, self.mu, self.y = reference, mu, float(y0)
        self.t_prev: float | None = None
        self.r_prev = 0.0

    def __call__(self, t: float) -> float:
        if self.t_prev is not None:
            lam = math.exp(self.mu * (t - self.t_prev))
            self.y = lam * self.y + (1.0 - lam) * self.r_prev
        self.t_prev, self.r_prev = t, self.reference(t)
        return self.y


class Table:
    """Values of a CSV column against time, held (zero-order) or linearly interpolated."""

    def __init__(self, file, time_column: int = 0, value_column: int = 1, interpolation: str = "hold"):
        import numpy as np

        try:
            rows = []
            with open(file) as f:
                for n, line in enumerate(f, start=1):
                    cells = [c for c in line.replace(",", " ").split()]
                    if not cells or cells[0].startswith("#"):
                        continue
                    try:
                        rows.append((float(cells[time_column]), float(cells[value_column])))
                    except (ValueError, IndexError):
                        if rows:
                            raise ReferenceError(f"{file}: row {n}: expected numbers in columns"
                                                 f" {time_column} and {value_column}") from None
        except OSError as exc:
            raise ReferenceError(f"{file}: cannot be read ({exc.strerror})") from None
        if not rows:
            raise ReferenceError(f"{file}: no data rows")
        self.t = np.array([r[0] for r in rows])
        self.v = np.array([r[1] for r in rows])
        if not (np.all(np.isfinite(self.t)) and np.all(np.isfinite(self.v))):
            raise ReferenceError(f"{file}: non-finite value")
        if np.any(np.diff(self.t) <= 0):
            raise ReferenceError(f"{file}: times must increase strictly")
        self.linear = interpolation == "linear"

    def __call__(self, t: float) -> float:
        import numpy as np

        if self.linear:
            return float(np.interp(t, self.t, self.v))
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        return float(self.v[max(i, 0)])


class WheelSpeeds:
    """Wheel-speed references (rad/s) of a path given as segments (start s, v m/s, yaw rate
    rad/s): omega_L = (v - yaw track/2) / r, omega_R = (v + yaw track/2) / r; optionally
    filtered by first-order dynamics ``mu``."""

    def __init__(self, segments, wheel_radius: float, track: float, mu: float | None = None):
        self.starts = [s[0] for s in segments]
        self.segments = segments
        self.r, self.track = wheel_radius, track
        left = lambda t: self._wheel(t, -1.0)      # noqa: E731
        right = lambda t: self._wheel(t, +1.0)     # noqa: E731
        if mu is None:
            self.left, self.right = left, right
        else:
            self.left, self.right = FirstOrder(left, mu), FirstOrder(right, mu)

    def twist(self, t: float) -> tuple[float, float]:
        i = bisect_right(self.starts, t)
        if not i:
            return 0.0, 0.0
        _, v, yaw = self.segments[i - 1]
        return v, yaw

    def _wheel(self, t: float, side: float) -> float:
        v, yaw = self.twist(t)
        return (v + side * yaw * self.track / 2.0) / self.r

    def __call__(self, t: float) -> tuple[float, float]:
        return self.left(t), self.right(t)


def make_signal(spec) -> Callable[[float], tuple]:
    """A callable t -> values for the targets of a :class:`~cosim.scenario.SignalSpec`,
    to be called at increasing communication points."""
    o = spec.options
    if spec.kind == "constant":
        value = o["value"]
        return lambda t: (value,)
    if spec.kind == "steps":
        ref = StepReference(o["steps"])
        return lambda t: (ref(t),)
    if spec.kind == "first_order":
        filt = FirstOrder(StepReference(o["steps"]), o["mu"], o["y0"])
        return lambda t: (filt(t),)
    if spec.kind == "csv":
        table = Table(o["file"], o["time_column"], o["value_column"], o["interpolation"])
        return lambda t: (table(t),)
    if spec.kind == "path":
        return WheelSpeeds(o["segments"], o["wheel_radius"], o["track"], o["mu"])
    raise ReferenceError(f"unknown signal kind {spec.kind!r}")
