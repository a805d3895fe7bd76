"""Run metrics, accumulated row by row (no need to keep the results in memory).

Over the window t >= ``metrics.start``:

* ``rmse_tracking``: RMSE of reference - output over every (reference, output) pair, e.g.
  (ctrl.y_bar, motor.omega_meas): the paper's RMSE of y_bar - y;
* ``rmse_model_error``, ``max_abs_model_error``: of EMC's e_m, over samples whose measurement
  arrived (e_m is 0 by construction when it was lost);
* ``frac_model_error_within_resolution``: share of those samples with |e_m| <= the encoder
  resolution (0.8726 rad/s by default);
* ``rms_u_trk``: RMS of the tracking commands.
"""

from __future__ import annotations

import math


class _Stat:
    __slots__ = ("n", "sum_sq", "max_abs", "n_within")

    def __init__(self):
        self.n, self.sum_sq, self.max_abs, self.n_within = 0, 0.0, 0.0, 0

    def add(self, x: float, within: float | None = None) -> None:
        self.n += 1
        self.sum_sq += x * x
        ax = abs(x)
        if ax > self.max_abs:
            self.max_abs = ax
        if within is not None and ax <= within:
            self.n_within += 1

    def rms(self) -> float | None:
        return math.sqrt(self.sum_sq / self.n) if self.n else None


class MetricsAccumulator:
    """Feed it every results row (:meth:`add`); :meth:`result` gives the metrics."""

    def __init__(self, columns: list[str], spec, *, valid_flag_of: dict[str, str]):
        index = {c: i for i, c in enumerate(columns)}
        self.spec = spec
        self.i_time, self.i_interval = index["time"], index["interval"]
        self.pairs = [(index[r], index[o]) for r, o in spec.tracking]
        # model-error column -> index of the 'lost' flag of the measurement it compares with
        self.errors = [(index[e], index.get(valid_flag_of.get(e, ""), None)) for e in spec.model_error]
        self.commands = [index[c] for c in spec.command]
        self.tracking, self.model_error, self.command = _Stat(), _Stat(), _Stat()
        self.n_steps = 0
        self.h_min, self.h_max, self.h_sum = math.inf, 0.0, 0.0
        self.t_first: float | None = None
        self.t_last = 0.0

    def add(self, row: list[float]) -> None:
        t, h = row[self.i_time], row[self.i_interval]
        self.n_steps += 1
        self.h_min = min(self.h_min, h)
        self.h_max = max(self.h_max, h)
        self.h_sum += h
        if self.t_first is None:
            self.t_first = t
        self.t_last = t + h
        if t < self.spec.start:
            return
        for r, o in self.pairs:
            self.tracking.add(row[r] - row[o])
        res = self.spec.encoder_resolution
        for e, lost in self.errors:
            if lost is None or not row[lost]:
                self.model_error.add(row[e], res)
        for u in self.commands:
            self.command.add(row[u])

    def result(self) -> dict:
        me = self.model_error
        out = {
            "rmse_tracking": self.tracking.rms(),
            "rmse_model_error": me.rms(),
            "max_abs_model_error": me.max_abs if me.n else None,
            "frac_model_error_within_resolution": (me.n_within / me.n) if me.n else None,
            "rms_u_trk": self.command.rms(),
            "n_steps": self.n_steps,
            "mean_interval_s": self.h_sum / self.n_steps if self.n_steps else None,
            "min_interval_s": self.h_min if self.n_steps else None,
            "max_interval_s": self.h_max if self.n_steps else None,
            "t_start": self.t_first,
            "t_end": self.t_last,
        }
        return out
