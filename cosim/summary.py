"""A sweep's summary: per grid point, the statistics of every metric over its seeds, and the
plot of one metric along one grid axis."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from .worker import METRIC_KEYS


def _number(x: str) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def write_summary(sweep_csv: Path, summary_csv: Path, grid_keys: list[str]) -> list[dict]:
    """Per grid point: n_runs, n_ok, n_failed and mean, std, min, max of each metric (ok runs)."""
    with open(sweep_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(tuple(row.get(k, "") for k in grid_keys), []).append(row)
    out = []
    for key, members in groups.items():
        ok = [r for r in members if r.get("status") == "ok"]
        entry = dict(zip(grid_keys, key))
        entry.update({"n_runs": len(members), "n_ok": len(ok), "n_failed": len(members) - len(ok)})
        for m in METRIC_KEYS:
            vals = [v for v in (_number(r.get(m)) for r in ok) if v is not None]
            n = len(vals)
            mean = sum(vals) / n if n else None
            std = math.sqrt(sum((v - mean) ** 2 for v in vals) / (n - 1)) if n > 1 else (0.0 if n else None)
            entry.update({f"{m}_mean": mean, f"{m}_std": std,
                          f"{m}_min": min(vals) if n else None, f"{m}_max": max(vals) if n else None})
        out.append(entry)
    out.sort(key=lambda e: [(_number(e[k]) if _number(e[k]) is not None else math.inf, str(e[k]))
                            for k in grid_keys])
    columns = grid_keys + ["n_runs", "n_ok", "n_failed"] + [f"{m}_{s}" for m in METRIC_KEYS
                                                          for s in ("mean", "std", "min", "max")]
    with open(summary_csv, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for e in out:
            w.writerow(["" if e.get(c) is None else e.get(c) for c in columns])
    return out


def plot_metric(summary_csv: Path, metric: str, axis: str, grid_keys: list[str], path: Path) -> Path:
    """``metric`` (mean ± std over seeds) against grid ``axis``, one line per other combination."""
    from .plots import _pyplot, save_figure

    if f"{metric}_mean" not in ("".join(f"{m}_mean," for m in METRIC_KEYS)).split(","):
        raise KeyError(f"unknown metric {metric!r} (metrics: {', '.join(METRIC_KEYS)})")
    with open(summary_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    others = [k for k in grid_keys if k != axis]
    lines: dict[tuple, list] = {}
    for r in rows:
        x, y = _number(r[axis]), _number(r[f"{metric}_mean"])
        if x is None or y is None:
            continue
        lines.setdefault(tuple(r[k] for k in others), []).append((x, y, _number(r[f"{metric}_std"]) or 0.0))
    if not lines:
        raise ValueError(f"no numeric {axis} / {metric} values to plot")
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, pts in sorted(lines.items()):
        pts.sort()
        ax.errorbar([p[0] for p in pts], [p[1] for p in pts], yerr=[p[2] for p in pts], marker="o",
                    capsize=3, label=", ".join(f"{k}={v}" for k, v in zip(others, label)) or None)
    ax.set_xlabel(axis)
    ax.set_ylabel(f"{metric} (mean ± std over seeds)")
    ax.grid(alpha=0.3)
    if others:
        ax.legend(fontsize=8)
    return save_figure(fig, path)
