"""``emc-cosim report``: the paper's experiments in co-simulation, side by side with its
numbers, and beyond them. Every multi-seed study runs on the sweep engine (Dask); figures are
drawn from representative runs (the scenario's own seed).

1. stability: lambda = exp(mu Ts) and the eigenvalues the controller's own gains give;
   the whole-loop spectral radius against the interval;
2. disturbance rejection (``motor_emc``): timestamps, y / y_m / y_bar, e_m against the encoder;
3. critical asynchronous timing (``critical_timing``): Ts from 10 ms to Ts,max for each design;
4. EMC vs PI at Ts in [10, 150] ms (``emc_vs_pi_emc`` / ``emc_vs_pi_pi``), without and with a
   controller-to-actuator delay;
5. beyond the paper: packet loss, longer actuation delays, the robot on paths
   (``robot_path_emc`` / ``robot_path_pi``), pose error.

Outputs: ``report.md`` (sections, figures, the table "paper vs this project"), ``summary.json``
(the numbers under stable keys), the figures, and every sweep's ``sweep.csv``/``summary.csv``.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from emc_fmu import EMCParams
from emc_fmu import constants as c
from emc_fmu.discretize import EULER, EXACT

from .analysis import (
    controller_eigenvalues,
    designed_eigenvalues,
    pose_errors,
    spectral_radius,
    stability_limit,
)
from .master import run_scenario
from .recorder import read_results, write_json
from .scenario import load
from .sweep import Sweep

RESOLUTION = c.ENCODER_RESOLUTION_RAD_S
PAPER = {"rmse_emc": c.PAPER_RMSE_EMC, "rmse_pi": c.PAPER_RMSE_PI,
         "rmse_ratio": c.PAPER_RMSE_EMC / c.PAPER_RMSE_PI, "critical_tmax_euler": 0.15}

SQUARE = [[0.0, 0.2, 0.0], [2.0, 0.0, 1.047198], [3.5, 0.2, 0.0], [5.5, 0.0, 1.047198],
          [7.0, 0.2, 0.0], [9.0, 0.0, 1.047198], [10.5, 0.2, 0.0], [12.5, 0.0, 1.047198]]
TURN = [[0.0, 0.2, 0.0], [2.0, 0.15, 0.785398], [4.0, 0.2, 0.0]]
STRAIGHT = [[0.0, 0.2, 0.0]]

_EXACT = "instances.ctrl.parameters.exact_discretization"
_TAU = "instances.ctrl.parameters.tau_m"


@dataclass(frozen=True)
class ReportConfig:
    """What the report runs. The EMC designs are override sets of the EMC scenarios; the
    design tau_m = 0.1 s is the 'slower design value' DESIGN.md §4 suspects the paper used
    (the paper does not state its internal model's tau_m)."""

    seeds: int = 10
    designs: dict = field(default_factory=lambda: {
        "euler": (f"{_EXACT}=false",),
        "euler_tau100": (f"{_EXACT}=false", f"{_TAU}=0.1"),
        "exact": (f"{_EXACT}=true",),
    })
    pi_overrides: tuple = ()
    tmax: tuple = (0.05, 0.075, 0.1, 0.125, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5)
    delay_max: float = 0.02                       # experiment 4: U[0, 20 ms] command delay
    delays: tuple = (0.01, 0.03, 0.05)            # experiment 5: U[0, max] command delays
    losses: dict = field(default_factory=lambda: {
        "bernoulli10": ("network.sensor.loss.kind=bernoulli", "network.sensor.loss.p=0.1"),
        "bernoulli30": ("network.sensor.loss.kind=bernoulli", "network.sensor.loss.p=0.3"),
        "gilbert_elliott": ("network.sensor.loss.kind=gilbert_elliott", "network.sensor.loss.p_gb=0.05",
                            "network.sensor.loss.p_bg=0.25", "network.sensor.loss.loss_bad=0.9"),
    })
    paths: dict = field(default_factory=lambda: {"straight": (STRAIGHT, 6.0), "turn": (TURN, 6.0),
                                                 "square": (SQUARE, 14.0)})
    duration: float = 10.0                        # motor experiments, s
    quick: bool = False

    def quickened(self) -> "ReportConfig":
        """A fast version (tests): one seed, short runs, fewer grid points."""
        return replace(self, seeds=1, tmax=(0.05, 0.15, 0.3), delays=(0.03,), duration=4.0,
                       losses={k: v for k, v in self.losses.items() if k == "bernoulli30"},
                       paths={"square": (SQUARE, 14.0)}, quick=True)


def _f(x) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _stat(rows: list[dict], key: str) -> dict:
    vals = [_f(r[key]) for r in rows if r["status"] == "ok" and _f(r.get(key)) is not None]
    n = len(vals)
    return {"mean": float(np.mean(vals)) if n else None,
            "std": float(np.std(vals, ddof=1)) if n > 1 else (0.0 if n else None),
            "min": min(vals) if n else None, "max": max(vals) if n else None,
            "n": n, "n_failed": sum(r["status"] != "ok" for r in rows)}


def _fmt(s: dict | None, digits: int = 3) -> str:
    if not s or s.get("mean") is None:
        return "–"
    text = f"{s['mean']:.{digits}f}"
    if s.get("n", 1) > 1:
        text += f" ± {s['std']:.{digits}f}"
    if s.get("n_failed"):
        text += f" ({s['n_failed']} failed)"
    return text


class Report:
    def __init__(self, out_dir: str | Path, config: ReportConfig = ReportConfig(), *,
                 workers: int | None = None, scheduler: str | None = None, fmu_dir: Path | None = None,
                 progress: bool = True, fmu_kind: str | None = None):
        self.out = Path(out_dir)
        self.fmu_kind = fmu_kind      # None: what each scenario says (the pythonfmu kind)
        self.cfg = config
        self.workers, self.scheduler, self.fmu_dir = workers, scheduler, fmu_dir
        self.progress = progress
        self.summary: dict = {}
        self.sections: list[str] = []
        self.client = None

    # .................................................................. plumbing
    def _say(self, text: str) -> None:
        if self.progress:
            print(text, file=sys.stderr, flush=True)

    def _sweep(self, tag: str, scenario: str, grids=(), overrides=(), *, keep_results=False) -> list[dict]:
        out = self.out / "sweeps" / tag
        if out.exists():
            shutil.rmtree(out)
        s = Sweep(scenario, [(k, list(v)) for k, v in grids], seeds=self.cfg.seeds, out_dir=out,
                  overrides=self._duration(scenario) + list(overrides), client=self.client, fmu_dir=self.fmu_dir, progress=self.progress,
                  plot=None, keep_results=keep_results, label=f"{tag:28s}")
        s.run()
        with open(out / "sweep.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        if keep_results:
            import hashlib
            for r in rows:
                path = out / "runs" / hashlib.sha1(r["run_id"].encode()).hexdigest()[:12] / "results.csv"
                r["_results"] = path if path.exists() else None
        return rows

    def _single(self, tag: str, scenario: str, overrides=(), *, plots=False):
        out = self.out / "runs" / tag
        result = run_scenario(load(scenario, self._duration(scenario) + list(overrides)), out, plots=plots,
                              fmu_dir=self.fmu_dir)
        res = read_results(out / "results.csv") if (out / "results.csv").exists() else None
        return result, res, out

    def _duration(self, scenario: str) -> list[str]:
        """The overrides of every run: the motor experiments last ``config.duration`` (the robot
        paths set their own), and the FMU kind when one was chosen."""
        kind = [f"master.fmu_kind={self.fmu_kind}"] if self.fmu_kind else []
        return kind + ([] if scenario.startswith("robot") else [f"duration={self.cfg.duration}"])

    def _figure(self, name: str) -> Path:
        return self.out / "figures" / name

    def _save(self, fig, name: str) -> None:
        from .plots import save_figure

        save_figure(fig, self._figure(name))

    # .................................................................. the run
    def run(self) -> dict:
        from distributed import Client, LocalCluster

        start = time.perf_counter()
        (self.out / "figures").mkdir(parents=True, exist_ok=True)
        cluster = None
        if self.scheduler:
            self.client = Client(self.scheduler, timeout="20s")
        else:
            import os
            cluster = LocalCluster(n_workers=self.workers or os.cpu_count() or 1, threads_per_worker=1,
                                   processes=True, dashboard_address=None, silence_logs=40)
            self.client = Client(cluster)
        try:
            steps = [("stability", self.stability), ("disturbance rejection", self.disturbance),
                     ("critical asynchronous timing", self.critical), ("EMC vs PI", self.emc_vs_pi),
                     ("beyond the paper", self.beyond)]
            for i, (title, fn) in enumerate(steps, start=1):
                self._say(f"== experiment {i}/{len(steps)}: {title}")
                fn()
        finally:
            self.client.close()
            if cluster is not None:
                cluster.close()
        self.summary.update({"seeds": self.cfg.seeds, "quick": self.cfg.quick,
                             "duration_s": self.cfg.duration, "paper": PAPER,
                             "wall_time_s": time.perf_counter() - start})
        write_json(self.out / "summary.json", self.summary)
        (self.out / "report.md").write_text(self.markdown())
        return self.summary

    # .................................................................. 1 stability
    def stability(self) -> None:
        from .plots import _pyplot

        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(6, 6))
        th = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(th), np.sin(th), "k", lw=0.8, label="unit circle")
        colors = {"reference": "tab:blue", "tracking": "tab:orange", "noise estimator": "tab:green"}
        for lo, hi, style, alpha in ((0.01, 0.03, "-", 1.0), (0.01, 0.15, "--", 0.5), (0.01, 0.5, ":", 0.35)):
            ts = np.linspace(lo, hi, 100)
            lam = designed_eigenvalues(ts)
            for name, values in lam.items():
                ax.plot(values[:, 0].real, values[:, 0].imag * 0, style, color=colors[name], alpha=alpha,
                        lw=3 if hi == 0.03 else 1.5,
                        label=f"λ {name}, Ts ∈ [{lo * 1e3:.0f}, {hi * 1e3:.0f}] ms" if name == "reference" or hi == 0.03 else None)
        worst = 0.0
        for method, marker in ((EULER, "x"), (EXACT, "+")):
            for ts in np.linspace(0.01, 0.03, 5):
                ev = controller_eigenvalues(ts, EMCParams(discretization=method))
                for name, values in ev.items():
                    worst = max(worst, float(np.max(np.abs(values))))
                    ax.plot(values.real, values.imag, marker, color=colors[name], ms=7)
        ax.plot([], [], "kx", label="controller's closed-loop eigenvalues, Euler")
        ax.plot([], [], "k+", label="controller's closed-loop eigenvalues, exact")
        ax.set_aspect("equal")
        ax.set_xlim(-1.1, 1.1)
        ax.set_ylim(-1.1, 1.1)
        ax.grid(alpha=0.3)
        ax.set_title("λ = exp(μ·Ts) of Table I (lines)\nand the controller's closed-loop eigenvalues (markers)",
                     fontsize=10)
        ax.legend(fontsize=7, loc="lower left")
        self._save(fig, "stability_polar.png")

        fig, ax = plt.subplots(figsize=(7, 4))
        ts = np.linspace(0.005, 0.5, 200)
        limits = {}
        for label, method, tau in (("Euler, design τm = 36 ms (plant's)", EULER, c.TAU_M_S),
                                   ("Euler, design τm = 0.1 s", EULER, 0.1),
                                   ("exact (ZOH), τm = 36 ms", EXACT, c.TAU_M_S)):
            rho = [spectral_radius(t, method, tau) for t in ts]
            ax.plot(ts * 1e3, rho, label=label)
            limits[label] = stability_limit(method, tau)
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_ylim(0, 2)
        ax.set_xlabel("fixed interval Ts (ms)")
        ax.set_ylabel("spectral radius of the whole loop")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        self._save(fig, "loop_spectral_radius.png")
        designed = designed_eigenvalues(np.linspace(0.01, 0.03, 50))
        self.summary.update({
            "max_abs_lambda_10_30ms": float(max(np.max(np.abs(v)) for v in designed.values())),
            "max_abs_controller_eigenvalue_10_30ms": worst,
            "loop_unstable_from_s_euler": stability_limit(EULER, c.TAU_M_S),
            "loop_unstable_from_s_euler_tau100": stability_limit(EULER, 0.1),
            "loop_unstable_from_s_exact": stability_limit(EXACT, c.TAU_M_S),
        })

    # .................................................................. 2 disturbance rejection
    def disturbance(self) -> None:
        rows = self._sweep("disturbance", "motor_emc")
        result, res, out = self._single("disturbance", "motor_emc", plots=True)
        for name in ("intervals.png", "speeds.png", "model_error.png", "commands.png"):
            if (out / name).exists():
                shutil.copy(out / name, self._figure(f"disturbance_{name}"))
        self.summary.update({
            "em_rms_nominal": _stat(rows, "rmse_model_error"),
            "em_max_nominal": _stat(rows, "max_abs_model_error"),
            "em_within_fraction_nominal": _stat(rows, "frac_model_error_within_resolution"),
            "rmse_nominal_emc": _stat(rows, "rmse_tracking"),
        })

    # .................................................................. 3 critical timing
    def critical(self) -> None:
        from .plots import _pyplot

        per_design = {}
        for design, overrides in self.cfg.designs.items():
            rows = self._sweep(f"critical_{design}", "critical_timing",
                               [("timing.max", self.cfg.tmax)], overrides)
            per_design[design] = rows
        em = {}
        critical = {}
        for design, rows in per_design.items():
            em[design] = {t: _stat([r for r in rows if _f(r["timing.max"]) == t], "rmse_model_error")
                          for t in self.cfg.tmax}
            seeds = sorted({int(r["seed"]) for r in rows})
            limits = []
            for seed in seeds:
                best = None
                for t in sorted(self.cfg.tmax):
                    r = next((r for r in rows if int(r["seed"]) == seed and _f(r["timing.max"]) == t), None)
                    ok = r is not None and r["status"] == "ok" and (_f(r["rmse_model_error"]) or math.inf) <= RESOLUTION
                    if not ok:
                        break
                    best = t
                limits.append(best if best is not None else 0.0)
            critical[design] = {"mean": float(np.mean(limits)), "min": min(limits), "max": max(limits),
                                "n": len(limits), "std": float(np.std(limits, ddof=1)) if len(limits) > 1 else 0.0,
                                "censored": max(limits) >= max(self.cfg.tmax), "per_seed": limits}
        self.summary["critical_em_rms"] = {d: {str(t): s for t, s in v.items()} for d, v in em.items()}
        for design, v in critical.items():
            self.summary[f"critical_tmax_{design}"] = v["mean"]
            self.summary[f"critical_tmax_{design}_detail"] = v

        plt = _pyplot()
        designs = list(self.cfg.designs)
        fig, axes = plt.subplots(len(designs), 1, figsize=(9, 2.8 * len(designs)), sharex=True)
        for ax, design in zip(np.atleast_1d(axes), designs):
            for t in self.cfg.tmax:
                _, res, _ = self._single(f"critical_{design}_{int(t * 1e3)}ms", "critical_timing",
                                         list(self.cfg.designs[design]) + [f"timing.max={t}"])
                if res is not None:
                    ax.plot(res["time"], np.clip(res["ctrl.y_m"], -5, 17), lw=0.9,
                            label=f"Ts ∈ [10, {t * 1e3:.0f}] ms")
            ax.axhline(6.0, color="k", ls="--", lw=0.8)
            ax.set_ylim(-5, 17)
            ax.set_ylabel("y_m (rad/s)")
            ax.set_title(f"design: {design}", fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, ncol=3)
        np.atleast_1d(axes)[-1].set_xlabel("time (s)")
        self._save(fig, "critical_ym.png")

        fig, ax = plt.subplots(figsize=(7, 4))
        for design in designs:
            xs = [t * 1e3 for t in self.cfg.tmax if em[design][t]["mean"] is not None]
            ys = [em[design][t]["mean"] for t in self.cfg.tmax if em[design][t]["mean"] is not None]
            es = [em[design][t]["std"] for t in self.cfg.tmax if em[design][t]["mean"] is not None]
            ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, label=design)
        ax.axhline(RESOLUTION, color="k", ls="--", lw=0.8, label=f"encoder resolution {RESOLUTION:.4f}")
        ax.set_yscale("log")
        ax.set_xlabel("Ts,max (ms), Ts uniform in [10 ms, Ts,max]")
        ax.set_ylabel("steady-state RMS e_m (rad/s)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        self._save(fig, "critical_em.png")

    # .................................................................. 4 EMC vs PI
    def emc_vs_pi(self) -> None:
        grid = [("network.actuator.delay.kind", ["none", "uniform"])]
        delay = [f"network.actuator.delay.max={self.cfg.delay_max}"]
        stats = {}
        for design, overrides in self.cfg.designs.items():
            rows = self._sweep(f"emc_vs_pi_emc_{design}", "emc_vs_pi_emc", grid, list(overrides) + delay)
            for kind in ("none", "uniform"):
                sub = [r for r in rows if r["network.actuator.delay.kind"] == kind]
                stats[(design, kind)] = (_stat(sub, "rmse_tracking"), _stat(sub, "rms_u_trk"))
        rows = self._sweep("emc_vs_pi_pi", "emc_vs_pi_pi", grid, list(self.cfg.pi_overrides) + delay)
        for kind in ("none", "uniform"):
            sub = [r for r in rows if r["network.actuator.delay.kind"] == kind]
            stats[("pi", kind)] = (_stat(sub, "rmse_tracking"), _stat(sub, "rms_u_trk"))
        s = self.summary
        for (who, kind), (rmse, utrk) in stats.items():
            suffix = "" if kind == "none" else "_delay"
            name = "rmse_pi" if who == "pi" else ("rmse_emc" if who == "exact" else f"rmse_emc_{who}")
            s[name + suffix] = rmse["mean"]
            s[name + suffix + "_detail"] = rmse
            s[name.replace("rmse", "rms_u_trk") + suffix] = utrk["mean"]
        for suffix in ("", "_delay"):
            emc, pi = s.get("rmse_emc" + suffix), s.get("rmse_pi" + suffix)
            s["rmse_ratio" + suffix] = emc / pi if emc is not None and pi else None
        self.emc_pi_stats = stats
        self._emc_pi_figures("", [])
        self._emc_pi_figures("_delay", ["network.actuator.delay.kind=uniform"] + delay)

    def _emc_pi_figures(self, suffix: str, extra: list[str]) -> None:
        from .plots import _pyplot

        runs = {}
        for label, scenario, overrides in (
                ("EMC (exact)", "emc_vs_pi_emc", list(self.cfg.designs["exact"])),
                ("EMC (Euler, τm = 0.1 s)", "emc_vs_pi_emc", list(self.cfg.designs.get("euler_tau100", ()))),
                ("PI", "emc_vs_pi_pi", list(self.cfg.pi_overrides))):
            tag = "emc_vs_pi_" + label.split()[0].lower() + ("_tuned" if "0.1" in label else "") + suffix
            _, res, _ = self._single(tag, scenario, overrides + extra)
            if res is not None:
                ref = res["ctrl.y_bar"] if "ctrl.y_bar" in res else res["ctrl.r"]
                runs[label] = (res, ref)
        plt = _pyplot()
        title = " with a U[0, %.0f ms] command delay" % (self.cfg.delay_max * 1e3) if suffix else ""
        fig, ax = plt.subplots(figsize=(9, 4))
        first = next(iter(runs.values()))
        ax.plot(first[0]["time"], first[1], "k--", lw=1.2, label="ȳ (reference trajectory)")
        for label, (res, _) in runs.items():
            ax.plot(res["time"], res["motor.omega_meas"], lw=0.9, label=f"y, {label}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("speed (rad/s)")
        ax.set_title(f"EMC vs PI, Ts ∈ [10, 150] ms{title}", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        self._save(fig, f"emc_vs_pi_outputs{suffix}.png")
        fig, ax = plt.subplots(figsize=(9, 3.5))
        for label, (res, ref) in runs.items():
            e = ref - res["motor.omega_meas"]
            ax.plot(res["time"], e, lw=0.8, label=f"{label}: RMSE {np.sqrt(np.mean(e ** 2)):.3f} rad/s")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("ȳ − y (rad/s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        self._save(fig, f"emc_vs_pi_error{suffix}.png")
        fig, ax = plt.subplots(figsize=(9, 3.5))
        for label, (res, _) in runs.items():
            ax.plot(res["time"], res["ctrl.u_trk"], lw=0.8, label=label)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("u_trk (V)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        self._save(fig, f"emc_vs_pi_utrk{suffix}.png")

    # .................................................................. 5 beyond
    def beyond(self) -> None:
        from .plots import _pyplot

        s = self.summary
        contenders = {"emc": ("emc_vs_pi_emc", list(self.cfg.designs["exact"])),
                      "emc_euler_tau100": ("emc_vs_pi_emc", list(self.cfg.designs.get("euler_tau100", ()))),
                      "pi": ("emc_vs_pi_pi", list(self.cfg.pi_overrides))}
        loss = {}
        for lname, overrides in self.cfg.losses.items():
            for who, (scenario, base) in contenders.items():
                rows = self._sweep(f"loss_{lname}_{who}", scenario, (), base + list(overrides))
                loss[(lname, who)] = _stat(rows, "rmse_tracking")
                s[f"rmse_{who}_loss_{lname}"] = loss[(lname, who)]["mean"]
                s[f"rmse_{who}_loss_{lname}_detail"] = loss[(lname, who)]
                if who == "emc":
                    s[f"lost_fraction_{lname}"] = (_stat(rows, "n_lost")["mean"] or 0) / \
                        max(_stat(rows, "n_steps")["mean"] or 1, 1)
        delay = {}
        for who, (scenario, base) in contenders.items():
            rows = self._sweep(f"delay_{who}", scenario, [("network.actuator.delay.max", self.cfg.delays)],
                               base + ["network.actuator.delay.kind=uniform"])
            for d in self.cfg.delays:
                st = _stat([r for r in rows if _f(r["network.actuator.delay.max"]) == d], "rmse_tracking")
                delay[(d, who)] = st
                s[f"rmse_{who}_delay{int(round(d * 1e3))}ms"] = st["mean"]
        self.loss_stats, self.delay_stats = loss, delay

        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(8, 4))
        names = list(self.cfg.losses)
        width = 0.25
        for i, who in enumerate(contenders):
            ys = [loss[(n, who)]["mean"] or 0.0 for n in names]
            es = [loss[(n, who)]["std"] or 0.0 for n in names]
            ax.bar(np.arange(len(names)) + (i - 1) * width, ys, width, yerr=es, capsize=3, label=who)
        ax.set_xticks(np.arange(len(names)), names)
        ax.set_ylabel("RMSE ȳ − y (rad/s)")
        ax.set_title("measurement loss, Ts ∈ [10, 150] ms", fontsize=10)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=8)
        self._save(fig, "loss_rmse.png")
        fig, ax = plt.subplots(figsize=(7, 4))
        for who in contenders:
            ax.errorbar([d * 1e3 for d in self.cfg.delays], [delay[(d, who)]["mean"] for d in self.cfg.delays],
                        yerr=[delay[(d, who)]["std"] or 0 for d in self.cfg.delays], marker="o", capsize=3, label=who)
        ax.set_xlabel("command delay uniform in [0, max] (ms)")
        ax.set_ylabel("RMSE ȳ − y (rad/s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        self._save(fig, "delay_rmse.png")

        self.pose_stats = {}
        fig, axes = plt.subplots(1, len(self.cfg.paths), figsize=(5 * len(self.cfg.paths), 5), squeeze=False)
        for ax, (path, (segments, duration)) in zip(axes[0], self.cfg.paths.items()):
            seg = "signals.0.segments=" + json.dumps(segments)
            drawn_ref = False
            for who, scenario, refs in (("emc", "robot_path_emc", ("left.y_bar", "right.y_bar")),
                                        ("pi", "robot_path_pi", ("left.r", "right.r"))):
                rows = self._sweep(f"robot_{path}_{who}", scenario, (), [seg, f"duration={duration}"],
                                   keep_results=True)
                errs = []
                for r in rows:
                    if r["status"] == "ok" and r.get("_results"):
                        res = read_results(r["_results"])
                        e = pose_errors(res, refs, c.WHEEL_RADIUS_M, c.TRACK_M)
                        errs.append(e)
                        if int(r["seed"]) == load(scenario).seed:
                            ax.plot(res["robot.x"], res["robot.y"], lw=1.0, label=f"{who.upper()}")
                            if not drawn_ref:
                                xr, yr, _ = e["reference"]
                                ax.plot(xr, yr, "k--", lw=0.8, label="reference (ȳ tracked exactly)")
                                drawn_ref = True
                for key in ("pose_rms_m", "pose_final_m", "heading_final_rad"):
                    vals = [e[key] for e in errs]
                    st = {"mean": float(np.mean(vals)) if vals else None,
                          "std": float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0, "n": len(vals),
                          "n_failed": len(rows) - len(vals)}
                    self.pose_stats[(path, who, key)] = st
                    s[f"{key.replace('_m', '').replace('_rad', '')}_{who}_{path}"] = st["mean"]
                s[f"rmse_wheels_{who}_{path}"] = _stat(rows, "rmse_tracking")["mean"]
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"path: {path}", fontsize=10)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        self._save(fig, "robot_paths.png")

    # .................................................................. report.md
    def markdown(self) -> str:
        s, cfg = self.summary, self.cfg
        n = cfg.seeds
        crit = {d: s.get(f"critical_tmax_{d}_detail") for d in cfg.designs}

        def ms(x):
            return "–" if x is None else f"{x * 1e3:.0f} ms"

        def crit_text(d):
            v = crit.get(d)
            if not v:
                return "–"
            text = f"{ms(v['mean'])}"
            if v["n"] > 1:
                text += (" (every seed)" if v["min"] == v["max"]
                         else f" (seeds: {ms(v['min'])} – {ms(v['max'])})")
            if v["censored"]:
                k = sum(x >= max(cfg.tmax) for x in v["per_seed"])
                text += f" — at least: {k} of {v['n']} seed(s) held up to the largest Ts,max tried"
            return text

        st = self.emc_pi_stats
        rmse = lambda who, kind: _fmt(st.get((who, kind), (None,))[0])   # noqa: E731
        ratio = s.get("rmse_ratio")
        ratio_d = s.get("rmse_ratio_delay")
        lines = [
            "# EMC of a networked DC motor and robot: the paper's experiments in co-simulation",
            "",
            f"Generated by `emc-cosim report{' --quick' if cfg.quick else ''} --seeds {n}` in"
            f" {s.get('wall_time_s', 0):.0f} s. Every number below is a mean ± standard deviation over"
            f" {n} seed(s) of the co-simulation (FMUs stepped by the fmpy master at irregular intervals),"
            " measured in this run; the multi-seed studies ran on the sweep engine (their `sweep.csv`"
            " and `summary.csv` are under `sweeps/`). Motor runs last"
            f" {cfg.duration:g} s.",
            "",
            "## Paper vs this project",
            "",
            "| quantity | paper (hardware) | this project (simulation) |",
            "|---|---|---|",
            f"| RMSE of ȳ − y, EMC, Ts ∈ [10, 150] ms | {PAPER['rmse_emc']} rad/s | exact discretisation:"
            f" {rmse('exact', 'none')}; Euler, design τm = 36 ms: {rmse('euler', 'none')};"
            f" Euler, design τm = 0.1 s: {rmse('euler_tau100', 'none')} |",
            f"| RMSE of ȳ − y, PI (Kp = 1.35, Ki = 11.25), same ȳ | {PAPER['rmse_pi']} rad/s | {rmse('pi', 'none')} |",
            f"| ratio EMC / PI | {PAPER['rmse_ratio']:.2f} | {('–' if ratio is None else f'{ratio:.2f}')} (exact EMC) |",
            f"| the same with a U[0, {cfg.delay_max * 1e3:.0f} ms] command delay: EMC / PI | – |"
            f" exact {rmse('exact', 'uniform')}; Euler τm = 0.1 s {rmse('euler_tau100', 'uniform')};"
            f" PI {rmse('pi', 'uniform')}; ratio {('–' if ratio_d is None else f'{ratio_d:.2f}')} |",
            f"| largest Ts,max with steady-state RMS e_m ≤ {RESOLUTION:.4f} rad/s, Euler (design τm = 36 ms)"
            f" | ≈ 150 ms (\"negligible e_m up to 150 ms\") | {crit_text('euler')} |",
            f"| the same, Euler with design τm = 0.1 s | – | {crit_text('euler_tau100')} |",
            f"| the same, exact discretisation | – | {crit_text('exact')} |",
            f"| RMS e_m, disturbance-rejection test, Ts ∈ [10, 30] ms | within the encoder resolution"
            f" {RESOLUTION:.4f} rad/s | {_fmt(s.get('em_rms_nominal'))} rad/s, max |e_m|"
            f" {_fmt(s.get('em_max_nominal'))}, share within the resolution {_fmt(s.get('em_within_fraction_nominal'), 3)} |",
            "",
            self._discussion(),
            "",
            "## 1. Stability",
            "",
            f"λ = exp(μ·Ts) for μR, μK, μN of Table I over Ts ∈ [10, 30] ms (thick), [10, 150] and"
            f" [10, 500] ms (thin); all real and inside the unit circle (largest |λ| on [10, 30] ms:"
            f" {s['max_abs_lambda_10_30ms']:.4f}). The crosses are the eigenvalues of the closed-loop"
            " matrices built from the gains the controller itself computes (noise estimator A − K C,"
            " reference a − b k_R, PI on the tracking error), for both discretisations: they fall on the"
            f" designed λ (largest modulus {s['max_abs_controller_eigenvalue_10_30ms']:.4f}).",
            "",
            "![stability](figures/stability_polar.png)",
            "",
            "Each sub-loop is stable by construction at every interval; the whole loop (plant + internal"
            " model + estimator + control law) is not, once the model is wrong. At a fixed interval, with"
            " a first-order plant of τm = 36 ms, its spectral radius reaches 1 at"
            f" Ts = {ms(s['loop_unstable_from_s_euler'])} for the paper's Euler model with the plant's τm,"
            f" at {ms(s['loop_unstable_from_s_euler_tau100'])} for Euler with a design τm of 0.1 s, and"
            f" {'never (up to 1 s)' if s['loop_unstable_from_s_exact'] is None else 'at ' + ms(s['loop_unstable_from_s_exact'])}"
            " for the exact discretisation.",
            "",
            "![loop spectral radius](figures/loop_spectral_radius.png)",
            "",
            "## 2. Disturbance rejection (right motor), Ts ∈ [10, 30] ms",
            "",
            "`emc-cosim run motor_emc`: +6 then −4 rad/s through EMC's first-order reference dynamics,"
            " Euler discretisation as in the paper, disturbance rejection on.",
            f" RMSE ȳ − y {_fmt(s.get('rmse_nominal_emc'))} rad/s; RMS e_m {_fmt(s.get('em_rms_nominal'))} rad/s,"
            f" max |e_m| {_fmt(s.get('em_max_nominal'))} rad/s against the encoder resolution of {RESOLUTION:.4f} rad/s"
            " (one count in 10 ms).",
            "",
            "![timestamps](figures/disturbance_intervals.png)",
            "![speeds](figures/disturbance_speeds.png)",
            "![model error](figures/disturbance_model_error.png)",
            "",
            "## 3. Critical asynchronous timing",
            "",
            "`emc-cosim run critical_timing --set timing.max=0.2`: constant 6 rad/s, Ts uniform in"
            " [10 ms, Ts,max]; steady-state (t ≥ 3 s) RMS of e_m per Ts,max and design:",
            "",
            "| Ts,max | " + " | ".join(cfg.designs) + " |",
            "|---|" + "---|" * len(cfg.designs),
        ]
        for t in cfg.tmax:
            lines.append(f"| {t * 1e3:.0f} ms | " + " | ".join(
                _fmt(s["critical_em_rms"][d][str(t)]) for d in cfg.designs) + " |")
        lines += [
            "",
            "Largest Ts,max with steady-state RMS e_m within the encoder resolution (every smaller"
            " Ts,max too): " + "; ".join(f"{d}: {crit_text(d)}" for d in cfg.designs) + ".",
            "",
            "![y_m](figures/critical_ym.png)",
            "![e_m](figures/critical_em.png)",
            "",
            "## 4. EMC vs PI, Ts ∈ [10, 150] ms",
            "",
            "`emc-cosim run emc_vs_pi_emc` and `emc-cosim run emc_vs_pi_pi`: both track the same"
            " reference trajectory ȳ (the PI gets it as its set-point); RMSE of ȳ − y over the whole run."
            f" With delay: the command reaches the motor U[0, {cfg.delay_max * 1e3:.0f} ms] after the"
            " sample (`--set network.actuator.delay.kind=uniform`), inserted as a communication point.",
            "",
            "| controller | RMSE, no delay | RMSE, with delay | RMS u_trk (V), no delay |",
            "|---|---|---|---|",
        ]
        for who, label in (("exact", "EMC, exact"), ("euler", "EMC, Euler, τm = 36 ms"),
                           ("euler_tau100", "EMC, Euler, τm = 0.1 s"), ("pi", "PI")):
            if (who, "none") in st:
                lines.append(f"| {label} | {rmse(who, 'none')} | {rmse(who, 'uniform')} |"
                             f" {_fmt(st[(who, 'none')][1])} |")
        lines += [
            "",
            "![outputs](figures/emc_vs_pi_outputs.png)",
            "![errors](figures/emc_vs_pi_error.png)",
            "![u_trk](figures/emc_vs_pi_utrk.png)",
            "",
            "With the command delay:",
            "",
            "![outputs](figures/emc_vs_pi_outputs_delay.png)",
            "![errors](figures/emc_vs_pi_error_delay.png)",
            "",
            "## 5. Beyond the paper",
            "",
            "### Measurement loss, Ts ∈ [10, 150] ms",
            "",
            "Packets from the encoder to the controller are lost (EMC runs its model open loop, the PI"
            " reuses the last measurement); RMSE of ȳ − y:",
            "",
            "| loss | " + " | ".join(("EMC exact", "EMC Euler τm = 0.1 s", "PI")) + " |",
            "|---|---|---|---|",
        ]
        for lname in cfg.losses:
            frac = s.get(f"lost_fraction_{lname}")
            lines.append(f"| {lname} ({'–' if frac is None else f'{frac:.0%}'} lost) | " + " | ".join(
                _fmt(self.loss_stats[(lname, w)]) for w in ("emc", "emc_euler_tau100", "pi")) + " |")
        lines += ["", "![loss](figures/loss_rmse.png)", "", "### Longer command delays", "",
                  "| delay | EMC exact | EMC Euler τm = 0.1 s | PI |", "|---|---|---|---|"]
        for d in cfg.delays:
            lines.append(f"| U[0, {d * 1e3:.0f} ms] | " + " | ".join(
                _fmt(self.delay_stats[(d, w)]) for w in ("emc", "emc_euler_tau100", "pi")) + " |")
        lines += ["", "![delay](figures/delay_rmse.png)", "",
                  "### The robot on a path, two EMC vs two PI, Ts ∈ [10, 150] ms", "",
                  "`emc-cosim run robot_path_emc` / `robot_path_pi` (the square). Pose error: distance"
                  " from where the robot would be if its wheels followed their reference trajectories ȳ"
                  " exactly (the same ȳ for both controllers).", "",
                  "| path | controller | RMS position error (m) | final position error (m) | final heading error (rad) |",
                  "|---|---|---|---|---|"]
        for path in cfg.paths:
            for who in ("emc", "pi"):
                lines.append(f"| {path} | {who.upper()} | " + " | ".join(
                    _fmt(self.pose_stats[(path, who, k)], 4)
                    for k in ("pose_rms_m", "pose_final_m", "heading_final_rad")) + " |")
        lines += ["", "![paths](figures/robot_paths.png)", ""]
        return "\n".join(lines) + "\n"

    def _discussion(self) -> str:
        s = self.summary
        out = ["Where the numbers differ from the paper, and why:", ""]
        emc, pi, euler = s.get("rmse_emc"), s.get("rmse_pi"), s.get("rmse_emc_euler")
        if emc is not None and pi is not None:
            better = "beats" if emc < pi else "does not beat"
            r_emc, r_pi = emc / PAPER["rmse_emc"], pi / PAPER["rmse_pi"]
            side = ("below" if max(r_emc, r_pi) < 1 else "above" if min(r_emc, r_pi) > 1 else "on both sides of")
            out.append(f"* EMC {better} PI at Ts ∈ [10, 150] ms (exact EMC {emc:.3f} vs PI {pi:.3f} rad/s,"
                       f" ratio {emc / pi:.2f} against the paper's {PAPER['rmse_ratio']:.2f}). The RMSEs are {side}"
                       f" the paper's ({r_emc:.2f}× and {r_pi:.2f}×): the simulated plant is the linear"
                       " second-order motor of Eq. (4) with an ideal encoder; it leaves out gear backlash,"
                       " Coulomb/static friction (available, off here), supply sag, motor-to-motor spread and"
                       " the hardware's own timing jitter, which hurt a fixed-gain PI most.")
        if euler is not None and emc is not None and euler > 3 * emc:
            lim = s.get("loop_unstable_from_s_euler")
            out.append(f"* The paper's Euler internal model with the plant's τm = 36 ms goes unstable here"
                       f" (RMSE {euler:.2f} rad/s at [10, 150] ms): A_c = 1 − Ts/τm turns negative past 36 ms,"
                       f" and the whole loop has a spectral radius above 1 from a fixed Ts of"
                       f" {'–' if lim is None else f'{lim * 1e3:.0f} ms'}. The paper does not state its model's τm;"
                       " with a slower design value (0.1 s, a design choice the method allows) Euler"
                       f" holds at [10, 150] ms (RMSE {s.get('rmse_emc_euler_tau100', float('nan')):.3f}), and the"
                       " exact discretisation holds at every interval tried.")
        crit_e = s.get("critical_tmax_euler_detail")
        if crit_e and crit_e["mean"] < PAPER["critical_tmax_euler"]:
            out.append(f"* The paper sees negligible e_m up to Ts,max = 150 ms with Euler; here Euler with"
                       f" τm = 36 ms keeps e_m within the encoder resolution only up to {crit_e['mean'] * 1e3:.0f} ms"
                       " (mean over seeds), as the loop analysis predicts. Either the paper's internal model used"
                       " a slower design τm (with 0.1 s it holds to"
                       f" {(s.get('critical_tmax_euler_tau100') or 0) * 1e3:.0f} ms here) or its effective"
                       " intervals were shorter than the timestamps; a simulation cannot tell which.")
        elif crit_e:
            out.append(f"* Euler with τm = 36 ms keeps e_m within the encoder resolution up to"
                       f" {crit_e['mean'] * 1e3:.0f} ms (paper: about 150 ms).")
        out.append("* Each run is one realisation of random timing; the spreads above are over seeds, not"
                   " over hardware runs, so the paper's single numbers are compared with means.")
        return "\n".join(out)


def run_report(out_dir, *, seeds: int | None = None, quick: bool = False,
               config: ReportConfig | None = None, **kwargs) -> dict:
    """Run every experiment and write the report; ``seeds`` defaults to 10 (1 with ``quick``)."""
    cfg = config or ReportConfig()
    if quick:
        cfg = cfg.quickened()
    if seeds is not None:
        if seeds < 1:
            raise ValueError(f"seeds = {seeds}: expected an integer >= 1")
        cfg = replace(cfg, seeds=seeds)
    return Report(out_dir, cfg, **kwargs).run()
