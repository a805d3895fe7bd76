"""Reference signals: piecewise-constant set-points and their first-order trajectory."""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from typing import Sequence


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


def first_order_trajectory(reference, times: Sequence[float], mu: float, y0: float = 0.0) -> list[float]:
    """y_bar at each communication point: the reference filtered by d y/dt = mu (y - r) with r
    held between the points -- the same trajectory EMC's reference dynamics generate."""
    out = [float(y0)]
    for k in range(1, len(times)):
        lam = math.exp(mu * (times[k] - times[k - 1]))
        out.append(lam * out[-1] + (1.0 - lam) * reference(times[k - 1]))
    return out
