"""Timing models: the sequence of communication points (sampling instants) of a run.

Every model is seeded and reproducible: the same seed gives the same instants on every
machine (numpy's PCG64 generator). ``points(duration)`` gives them all at once;
``chunks(duration, size)`` gives the same instants, bit for bit, a block at a time, so that a
run of any length needs memory for one block only: each block holds up to ``size`` intervals,
and consecutive blocks share their boundary point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator

import numpy as np

CHUNK = 4096          # intervals per block of communication points


class TimingError(ValueError):
    """A timing model is given values it cannot use."""


def _blocks(t: np.ndarray, size: int) -> Iterator[np.ndarray]:
    """The points ``t`` as blocks of ``size`` intervals sharing their boundary points."""
    for k in range(0, len(t) - 1, size):
        yield t[k:k + size + 1]


def _check_size(size: int) -> int:
    if not isinstance(size, int) or size < 1:
        raise TimingError(f"chunk size = {size!r}: expected an integer >= 1")
    return size


def _positive(name: str, value: float) -> float:
    x = float(value)
    if not math.isfinite(x) or x <= 0.0:
        raise TimingError(f"{name} = {value!r}: expected a finite interval > 0 s")
    return x


@dataclass(frozen=True)
class FixedTiming:
    """Every interval equals ``step`` (s)."""

    step: float

    def __post_init__(self) -> None:
        _positive("timing.step", self.step)

    def points(self, duration: float) -> np.ndarray:
        """Communication points 0 = t_0 < ... < t_N = duration (the last one clipped)."""
        duration = _positive("duration", duration)
        n = max(1, math.ceil(duration / self.step - 1e-9))
        t = np.arange(n + 1, dtype=float) * self.step
        t[-1] = duration
        return t

    def chunks(self, duration: float, size: int = CHUNK) -> Iterator[np.ndarray]:
        """:meth:`points` in blocks of ``size`` intervals."""
        duration, size = _positive("duration", duration), _check_size(size)
        n = max(1, math.ceil(duration / self.step - 1e-9))
        for k0 in range(0, n, size):
            k1 = min(n, k0 + size)
            t = np.arange(k0, k1 + 1, dtype=float) * self.step
            if k1 == n:
                t[-1] = duration
            yield t


@dataclass(frozen=True)
class UniformTiming:
    """Intervals drawn independently, uniform in [``min``, ``max``] (s), from ``seed``."""

    min: float
    max: float
    seed: int = 0

    def __post_init__(self) -> None:
        _positive("timing.min", self.min)
        _positive("timing.max", self.max)
        if self.max < self.min:
            raise TimingError(f"timing.max = {self.max!r} s: expected >= timing.min = {self.min!r} s")

    def points(self, duration: float) -> np.ndarray:
        duration = _positive("duration", duration)
        rng = np.random.default_rng(self.seed)
        n_guess = int(duration / self.min) + 2
        h = rng.uniform(self.min, self.max, size=n_guess) if self.max > self.min \
            else np.full(n_guess, self.min)
        t = np.concatenate(([0.0], np.cumsum(h)))
        # a point within rounding of the duration is the end (no sliver of an interval after it)
        n = max(1, int(np.searchsorted(t, duration - 1e-9 * self.max, side="left")))
        t = t[: n + 1].copy()
        t[-1] = duration
        return t

    def chunks(self, duration: float, size: int = CHUNK) -> Iterator[np.ndarray]:
        """:meth:`points` in blocks of ``size`` intervals: the same draws in the same order,
        the same sequential sums (each block's cumulative sum starts from the last point)."""
        duration, size = _positive("duration", duration), _check_size(size)
        rng = np.random.default_rng(self.seed)
        limit = duration - 1e-9 * self.max
        start = np.zeros(1)
        if limit <= 0.0:                      # the first point is already the end
            yield np.array([0.0, duration])
            return
        while True:
            h = rng.uniform(self.min, self.max, size=size) if self.max > self.min \
                else np.full(size, self.min)
            t = np.cumsum(np.concatenate((start, h)))
            stop = int(np.searchsorted(t, limit, side="left"))
            if stop <= size:                  # t[stop] is the first point at the end
                t = t[: stop + 1].copy()
                t[-1] = duration
                yield t
                return
            yield t
            start = t[-1:]


@dataclass(frozen=True)
class ReplayTiming:
    """The communication points are exactly the sample times of a recorded timestamp file:
    a CSV (or whitespace) table, one sample time (s) per row in column ``column``; a first row
    that is not a number is taken as a header. Times must be finite and strictly increasing."""

    file: str
    column: int = 0

    def load(self) -> np.ndarray:
        path = self.file
        try:
            with open(path) as f:
                lines = [(n, ln.strip()) for n, ln in enumerate(f, start=1)
                         if ln.strip() and not ln.lstrip().startswith("#")]
        except OSError as exc:
            raise TimingError(f"timing.file = {path!r}: cannot be read ({exc.strerror})") from None
        values, rows = [], []
        for k, (n, line) in enumerate(lines):
            cells = [c.strip() for c in (line.split(",") if "," in line else line.split())]
            try:
                values.append(float(cells[self.column]))
                rows.append(n)
            except (IndexError, ValueError):
                if k == 0:
                    continue                            # a header
                raise TimingError(f"timing.file = {path!r}: row {n}: expected a time in column"
                                  f" {self.column}, got {line!r}") from None
        t = np.array(values, dtype=float)
        if len(t) < 2:
            raise TimingError(f"timing.file = {path!r}: expected at least two sample times,"
                              f" got {len(t)}")
        if not np.all(np.isfinite(t)):
            raise TimingError(f"timing.file = {path!r}: row {rows[int(np.argmin(np.isfinite(t)))]}"
                              " is not a finite time")
        bad = np.nonzero(np.diff(t) <= 0)[0]
        if len(bad):
            i = int(bad[0])
            raise TimingError(f"timing.file = {path!r}: times must increase strictly; {float(t[i + 1])!r}"
                              f" follows {float(t[i])!r}")
        return t

    def points(self, duration: float) -> np.ndarray:
        """The file's times from the first one up to first + duration (none added)."""
        duration = _positive("duration", duration)
        t = self.load()
        end = t[0] + duration
        # a sample at exactly first + duration is kept despite the rounding of that sum (and of
        # a duration computed as a difference of file times): a few ulps of the largest term
        tol = 4.0 * math.ulp(max(abs(float(t[0])), abs(end), duration))
        t = t[t <= end + tol]
        if len(t) < 2:
            raise TimingError(f"timing.file = {self.file!r}: no interval within duration {duration} s")
        return t

    def chunks(self, duration: float, size: int = CHUNK) -> Iterator[np.ndarray]:
        """:meth:`points` in blocks of ``size`` intervals (the file is read whole)."""
        size = _check_size(size)
        return _blocks(self.points(duration), size)


def timing_model(spec, seed: np.random.SeedSequence):
    """The timing model of a scenario's ``[timing]`` (a :class:`~cosim.scenario.TimingSpec`)."""
    if spec.kind == "fixed":
        return FixedTiming(spec.step)
    if spec.kind == "uniform":
        return UniformTiming(spec.min, spec.max, seed=seed)
    return ReplayTiming(str(spec.file), spec.column)
