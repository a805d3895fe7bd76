"""Streaming results: one CSV row per communication point, written as the run goes.

Rows are buffered and flushed every ``flush_every`` rows (and on close; the master also flushes
at least every second), so memory stays flat for any run length and a run that fails leaves
every row before the failure on disk. Rows hold floats and ints (Booleans as 0/1), written
with 17 significant digits (``%.17g``): every double reads back bit for bit.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path


class Recorder:
    """Write ``columns`` then rows of numbers to ``path`` (a CSV file)."""

    def __init__(self, path: Path, columns: list[str], *, flush_every: int = 200):
        self.path = Path(path)
        self.columns = list(columns)
        self.flush_every = flush_every
        self._file = open(self.path, "w", newline="")
        self._writer = csv.writer(self._file)
        self._writer.writerow(self.columns)
        self._format = ",".join(["%.17g"] * len(self.columns)) + "\n"
        self._buffer: list[str] = []
        self.n_rows = 0

    def add(self, row: list[float]) -> None:
        self._buffer.append(self._format % tuple(row))
        self.n_rows += 1
        if len(self._buffer) >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        if self._buffer:
            self._file.writelines(self._buffer)
            self._buffer.clear()
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self.flush()
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` as JSON atomically (a partial file is never left behind)."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(_clean(data), indent=2, sort_keys=False) + "\n")
    tmp.replace(path)


def _clean(x):
    """JSON has no NaN/inf: they become null (and never appear in our metrics otherwise)."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def read_results(path: Path):
    """results.csv as a dict of numpy arrays (column name -> values)."""
    import numpy as np

    with open(path) as f:
        header = next(csv.reader(f))
    if not header:
        raise ValueError(f"{path}: empty results file")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        return {c: np.empty(0) for c in header}
    return {c: data[:, i] for i, c in enumerate(header)}
