"""Reading a run's results, and writing its JSON files atomically.

The results are written as the run goes by the observers of :mod:`cosim.observers`:
``results.csv`` (one row per recorded communication point, every value with 17 significant
digits, so every double reads back bit for bit) and/or ``results.npy``.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path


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
    """results.csv (or results.npy) as a dict of numpy arrays (column name -> values)."""
    import numpy as np

    if Path(path).suffix == ".npy":
        data = np.load(path)
        return {c: np.array(data[c]) for c in data.dtype.names}
    with open(path) as f:
        header = next(csv.reader(f))
    if not header:
        raise ValueError(f"{path}: empty results file")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        return {c: np.empty(0) for c in header}
    return {c: data[:, i] for i, c in enumerate(header)}
