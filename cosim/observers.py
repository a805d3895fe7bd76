"""What watches a run: the results files, the metrics, the progress. Each observer takes blocks
of results rows (a 2-D float array, one row per communication point, the plan's columns) as
the run produces them, and keeps nothing but running sums: memory stays flat for any run.

* :class:`Results` writes ``results.csv`` (through the writer process of
  :mod:`cosim.csvwriter`, on another core) and/or ``results.npy`` (the rows as they are, a
  structured array with one named float64 field per column), every ``every``-th point, all
  columns or the chosen ones;
* :class:`Metrics` gives the numbers of metrics.json, bit for bit those of summing row by row
  (sequential sums, see :func:`_seq_sum`);
* :class:`Progress` prints how far the run is, every few seconds.
"""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

WRITER = Path(__file__).with_name("csvwriter.py")


class ResultsError(OSError):
    """The results could not be written (disk full, the writer process died...)."""


class CsvFile:
    """results.csv, formatted and written by a child process (``python -I csvwriter.py``)."""

    def __init__(self, path: Path, columns: list[str]):
        self.path = Path(path)
        self._proc = subprocess.Popen([sys.executable, "-I", str(WRITER)], stdin=subprocess.PIPE,
                                      stderr=subprocess.PIPE)
        try:                     # Linux: a 1 MiB pipe, room for a second of rows or more
            import fcntl
            fcntl.fcntl(self._proc.stdin.fileno(), 1031, 1 << 20)   # F_SETPIPE_SZ
        except (ImportError, OSError):
            pass
        header = json.dumps({"path": str(self.path.resolve()), "columns": list(columns)}).encode()
        self._send(struct.pack("<Q", len(header)) + header)

    def _send(self, data: bytes) -> None:
        try:
            self._proc.stdin.write(data)
            self._proc.stdin.flush()
        except (BrokenPipeError, OSError):
            self._proc.wait()
            raise ResultsError(f"{self.path}: the results writer stopped"
                               f" ({self._proc.stderr.read().decode(errors='replace').strip()[-500:]})") from None

    def write(self, block: np.ndarray) -> None:
        self._send(np.ascontiguousarray(block, dtype="<f8").tobytes())

    def close(self, timeout: float = 60.0) -> None:
        if self._proc.stdin.closed:
            return
        self._proc.stdin.close()
        try:
            rc = self._proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            raise ResultsError(f"{self.path}: the results writer did not finish in {timeout:g} s") from None
        err = self._proc.stderr.read().decode(errors="replace").strip()
        if rc != 0:
            raise ResultsError(f"{self.path}: the results writer failed (exit status {rc}): {err[-500:]}")


class NpyFile:
    """results.npy: a structured array, one float64 field per column; its header is
    rewritten at every flush, so the file is a valid array of the rows written so far."""

    def __init__(self, path: Path, columns: list[str]):
        self.path = Path(path)
        self.descr = [(c, "<f8") for c in columns]
        self.n_rows = 0
        # room for the longest shape ever written; numpy reads headers up to 10 000 bytes
        # without being told (np.load(..., max_header_size=...) for more columns)
        longest = repr({"descr": self.descr, "fortran_order": False, "shape": (2**63,)})
        self.HEADER = (len(longest) + 12 + 1 + 63) // 64 * 64
        self._file = open(self.path, "wb")
        self._header()

    def _header(self) -> None:
        text = repr({"descr": self.descr, "fortran_order": False, "shape": (self.n_rows,)})
        body = (text + " " * (self.HEADER - 12 - len(text) - 1) + "\n").encode("latin1")
        if len(body) + 12 != self.HEADER:
            raise ResultsError(f"{self.path}: too many columns for the .npy header")
        self._file.seek(0)           # format 2.0: a 4-byte header length
        self._file.write(b"\x93NUMPY\x02\x00" + struct.pack("<I", len(body)) + body)
        self._file.seek(0, 2)

    def write(self, block: np.ndarray) -> None:
        self._file.write(np.ascontiguousarray(block, dtype="<f8").tobytes())
        self.n_rows += len(block)
        self._header()
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


class Results:
    """The results files of a run: ``formats`` ('csv', 'npy'), every ``every``-th point,
    the ``columns`` chosen (indices into the plan's columns)."""

    def __init__(self, out_dir: Path, columns: list[str], *, formats=("csv",), every: int = 1,
                 chosen: list[int] | None = None):
        self.every = every
        self.chosen = chosen
        names = [columns[i] for i in chosen] if chosen is not None else list(columns)
        self.files = []
        try:
            if "csv" in formats:
                self.files.append(CsvFile(Path(out_dir) / "results.csv", names))
            if "npy" in formats:
                self.files.append(NpyFile(Path(out_dir) / "results.npy", names))
        except OSError as exc:
            self.close()
            raise ResultsError(f"{exc.filename or out_dir}: cannot be written ({exc.strerror})") from None
        except BaseException:
            self.close()
            raise
        self.n_rows = 0
        self._next = 0                   # index of the next point to record

    def observe(self, block: np.ndarray, first: int) -> None:
        """Rows ``first .. first + len(block) - 1`` of the run."""
        if self.every > 1:
            start = (self._next - first) % self.every if self._next >= first else 0
            block = block[start::self.every]
            self._next = first + start + len(block) * self.every
        if self.chosen is not None:
            block = block[:, self.chosen]
        if len(block):
            for f in self.files:
                f.write(block)
            self.n_rows += len(block)

    def close(self, timeout: float = 60.0) -> None:
        """Close every file (the CSV writer is waited for up to ``timeout`` s)."""
        errors = []
        for f in self.files:
            try:
                f.close(timeout) if isinstance(f, CsvFile) else f.close()
            except ResultsError as exc:
                errors.append(str(exc))
        if errors:
            raise ResultsError("; ".join(errors))


def _seq_sum(total: float, x: np.ndarray) -> float:
    """``total + x[0] + x[1] + ...`` added left to right, as a running Python sum would (so the
    metrics are bit for bit those of adding row by row; np.sum adds pairwise)."""
    if len(x) == 0:
        return total
    return float(np.cumsum(np.concatenate(([total], x)))[-1])


class _Stat:
    def __init__(self):
        self.n, self.sum_sq, self.max_abs, self.n_within = 0, 0.0, 0.0, 0

    def add(self, x: np.ndarray, within: float | None = None) -> None:
        if len(x) == 0:
            return
        self.n += len(x)
        self.sum_sq = _seq_sum(self.sum_sq, x * x)
        ax = np.abs(x)
        self.max_abs = max(self.max_abs, float(ax.max()))
        if within is not None:
            self.n_within += int(np.count_nonzero(ax <= within))

    def rms(self) -> float | None:
        return math.sqrt(self.sum_sq / self.n) if self.n else None


class Metrics:
    """The metrics of metrics.json, from blocks of rows. Over the window t >= ``metrics.start``:

    * ``rmse_tracking``: RMSE of reference - output over every (reference, output) pair, e.g.
      (ctrl.y_bar, motor.omega_meas): the paper's RMSE of y_bar - y;
    * ``rmse_model_error``, ``max_abs_model_error``: of EMC's e_m, over samples whose
      measurement arrived (e_m is 0 by construction when it was lost);
    * ``frac_model_error_within_resolution``: share of those samples with |e_m| <= the encoder
      resolution (0.8726 rad/s by default);
    * ``rms_u_trk``: RMS of the tracking commands;

    and over the whole run the number of steps, the mean, smallest and largest interval.
    """

    def __init__(self, columns: list[str], spec, *, valid_flag_of: dict[str, str]):
        index = {c: i for i, c in enumerate(columns)}
        self.spec = spec
        self.i_time, self.i_interval = index["time"], index["interval"]
        self.pairs = ([index[r] for r, _ in spec.tracking], [index[o] for _, o in spec.tracking])
        self.errors = [index[e] for e in spec.model_error]
        self.error_flags = [index.get(valid_flag_of.get(e, "")) for e in spec.model_error]
        self.commands = [index[c] for c in spec.command]
        self.tracking, self.model_error, self.command = _Stat(), _Stat(), _Stat()
        self.n_steps, self.h_sum = 0, 0.0
        self.h_min, self.h_max = math.inf, 0.0
        self.t_first: float | None = None
        self.t_last = 0.0

    def observe(self, block: np.ndarray, first: int) -> None:
        if len(block) == 0:
            return
        t, h = block[:, self.i_time], block[:, self.i_interval]
        self.n_steps += len(block)
        self.h_min, self.h_max = min(self.h_min, float(h.min())), max(self.h_max, float(h.max()))
        self.h_sum = _seq_sum(self.h_sum, h)
        if self.t_first is None:
            self.t_first = float(t[0])
        self.t_last = float(t[-1] + h[-1])
        rows = block[t >= self.spec.start]
        if self.pairs[0]:                       # row by row, pair by pair
            self.tracking.add((rows[:, self.pairs[0]] - rows[:, self.pairs[1]]).ravel())
        if self.errors:                         # only the samples whose measurement arrived
            values = rows[:, self.errors]
            kept = np.ones(values.shape, dtype=bool)
            for j, flag in enumerate(self.error_flags):
                if flag is not None:
                    kept[:, j] = rows[:, flag] == 0
            self.model_error.add(values[kept], self.spec.encoder_resolution)
        if self.commands:
            self.command.add(rows[:, self.commands].ravel())

    def result(self) -> dict:
        me = self.model_error
        return {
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


class Progress:
    """Prints ``t / duration`` to ``stream`` at most every ``every_s`` seconds."""

    def __init__(self, name: str, duration: float, stream=sys.stderr, every_s: float = 2.0):
        self.name, self.duration, self.stream, self.every_s = name, duration, stream, every_s
        self._last = time.perf_counter()

    def observe(self, block: np.ndarray, first: int) -> None:
        now = time.perf_counter()
        if len(block) and now - self._last >= self.every_s:
            t = float(block[-1, 0] + block[-1, 1])
            print(f"{self.name}: t = {t:.6g} of {self.duration:g} s ({t / self.duration:.0%}),"
                  f" {first + len(block)} steps", file=self.stream, flush=True)
            self._last = now
