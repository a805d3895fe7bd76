"""PNG figures of a run, drawn from its results.csv (matplotlib, no display needed)."""

from __future__ import annotations

import math
from pathlib import Path

from .recorder import read_results


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path) -> Path:
    """Lay out, write as PNG and close ``fig``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_run(out_dir: Path, scenario, columns: list[str]) -> list[Path]:
    """speeds.png, model_error.png, intervals.png, commands.png (and xy.png) in ``out_dir``."""
    plt = _pyplot()
    out_dir = Path(out_dir)
    r = read_results(out_dir / "results.csv")
    t = r["time"]
    m = scenario.metrics
    written = []

    def save(fig, name):
        written.append(save_figure(fig, out_dir / name))

    if m.tracking:
        fig, ax = plt.subplots(figsize=(9, 4))
        for ref, out in m.tracking:
            ax.plot(t, r[out], lw=0.9, label=f"{out} (y)")
            ax.plot(t, r[ref], "--", lw=1.2, label=f"{ref} (reference)")
            y_m = f"{out.split('.')[0]}.y_m"
            ctrl_ym = f"{ref.split('.')[0]}.y_m"
            if ctrl_ym in r:
                ax.plot(t, r[ctrl_ym], lw=0.8, alpha=0.8, label=f"{ctrl_ym} (model)")
            elif y_m in r:
                ax.plot(t, r[y_m], lw=0.8, alpha=0.8, label=y_m)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("speed (rad/s)")
        ax.set_title(f"{scenario.name}: speeds")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
        save(fig, "speeds.png")

    if m.model_error:
        fig, ax = plt.subplots(figsize=(9, 3.5))
        for e in m.model_error:
            ax.plot(t, r[e], lw=0.8, label=e)
        res = m.encoder_resolution
        if res > 0:
            ax.axhline(res, color="k", ls="--", lw=0.8, label=f"encoder resolution ±{res:g} rad/s")
            ax.axhline(-res, color="k", ls="--", lw=0.8)
        h = r["interval"]
        per_sample = 2 * math.pi / (720 * h)
        ax.plot(t, per_sample, color="gray", lw=0.5, alpha=0.6, label="2π/(720·h) at each sample")
        ax.plot(t, -per_sample, color="gray", lw=0.5, alpha=0.6)
        lim = max(2 * res, 1e-6)
        ax.set_ylim(-lim * 1.5, lim * 1.5)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("model error e_m (rad/s)")
        ax.set_title(f"{scenario.name}: model error")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
        save(fig, "model_error.png")

    fig, ax = plt.subplots(figsize=(9, 3))
    ax.plot(t, r["interval"] * 1e3, ".", ms=2)
    lost = [c for c in columns if c.endswith(".lost")]
    for c in lost:
        mask = r[c] > 0.5
        if mask.any():
            ax.plot(t[mask], r["interval"][mask] * 1e3, "x", ms=4, label=f"lost: {c[:-5]}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("interval (ms)")
    ax.set_title(f"{scenario.name}: communication intervals")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    save(fig, "intervals.png")

    controllers = {i.name for i in scenario.instances if i.role == "controller"}
    commands = [c.src for c in scenario.connections if c.src.split(".")[0] in controllers]
    commands += list(m.command)
    commands += [f"{c.split('.')[0]}.u_d" for c in m.command]
    commands = [c for c in dict.fromkeys(commands) if c in r]
    if commands:
        fig, ax = plt.subplots(figsize=(9, 3.5))
        for c in commands:
            ax.plot(t, r[c], lw=0.8, label=c)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("command (V)")
        ax.set_title(f"{scenario.name}: commands")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, "commands.png")

    xy = scenario.plots["xy"]
    if len(xy) >= 2:
        fig, ax = plt.subplots(figsize=(5, 5))
        for i in range(0, len(xy) - 1, 2):
            ax.plot(r[xy[i]], r[xy[i + 1]], lw=1.0, label=f"{xy[i]}, {xy[i + 1]}")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, "xy.png")
    return written
