"""Parameter sweeps and Monte Carlo studies on Dask: the cartesian product of grids x seeds,
each point one co-simulation run.

Runs go to a ``dask.distributed`` cluster: a ``LocalCluster`` with one single-threaded worker
process per core by default, or an existing cluster (``--scheduler tcp://host:port``). The
workers need not share a file system with the client: every file a run needs (the FMUs, a
replayed timestamp file, CSV signals) is read by the client, sent once to each worker
(``scatter(broadcast=True)``) and cached there by content hash; each worker process extracts
and loads each FMU once and reuses it for all its runs (``cosim.worker``). Short runs go in
batches, about four tasks per worker, so that the scheduler's cost per task is paid per batch.

``sweep.csv`` gets one row per run as runs finish (grid values, seed, every metric, status,
error), so an interrupted or crashed sweep keeps what was done and ``--resume`` skips it.
``summary.csv`` has mean, std, min and max of every metric per grid point.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .scenario import Scenario, ScenarioError, load, parse_override
from .summary import plot_metric, write_summary
from .worker import METRIC_KEYS, run_points

ASSET = "asset://"


class SweepError(ValueError):
    """A sweep that cannot start (bad grid, resume of another sweep...)."""


# ------------------------------------------------------------------------------ planning
def parse_grid(text: str) -> tuple[str, list]:
    """``key=v1,v2,...`` -> (key, values); each value read as TOML (numbers, true, "x")."""
    if "=" not in text:
        raise SweepError(f"--grid {text!r}: expected key=v1,v2,...")
    key, values = text.split("=", 1)
    key = key.strip()
    items = [v.strip() for v in values.split(",")]
    if not key or not values.strip() or any(not v for v in items):
        raise SweepError(f"--grid {text!r}: expected key=v1,v2,... with no empty value")
    parsed = [parse_override(f"{key}={v}")[1] for v in items]
    if len(set(map(repr, parsed))) != len(parsed):
        raise SweepError(f"--grid {text!r}: repeated value")
    return key, parsed


@dataclass(frozen=True)
class Point:
    run_id: str
    grid: tuple[tuple[str, Any], ...]
    seed: int

    @property
    def overrides(self) -> list[str]:
        return [f"{k}={json.dumps(v)}" for k, v in self.grid] + [f"seed={self.seed}"]

    @property
    def grid_id(self) -> str:
        return "|".join(f"{k}={v!r}" for k, v in self.grid) or "(base)"


def plan(grids: list[tuple[str, list]], seeds: list[int]) -> list[Point]:
    keys = [k for k, _ in grids]
    if len(set(keys)) != len(keys):
        raise SweepError(f"--grid: key given twice in {keys}")
    if "seed" in keys:
        raise SweepError("--grid seed=...: use --seeds for Monte Carlo over seeds")
    points = []
    for combo in itertools.product(*[v for _, v in grids]):
        grid = tuple(zip(keys, combo))
        for seed in seeds:
            rid = "|".join([f"{k}={v!r}" for k, v in grid] + [f"seed={seed}"])
            points.append(Point(rid, grid, seed))
    return points


def _asset_paths(sc: Scenario, fmu_dir: Path) -> dict[str, Path]:
    """Key in the raw scenario -> the local file a run needs."""
    from .system import BUNDLED_FMUS

    out = {}
    for inst in sc.instances:
        path = fmu_dir / f"{inst.fmu}.fmu" if inst.fmu in BUNDLED_FMUS else Path(inst.fmu)
        out[f"instances.{inst.name}.fmu"] = path
    if sc.timing.kind == "replay":
        out["timing.file"] = sc.timing.file
    for k, s in enumerate(sc.signals):
        if s.kind == "csv":
            out[f"signals.{k}.file"] = s.options["file"]
    return out


# ------------------------------------------------------------------------------ the client side
class Progress:
    """Runs done / total, failures and ETA on one line (stderr)."""

    def __init__(self, total: int, done: int = 0, stream=sys.stderr, enabled: bool = True,
                 label: str = ""):
        self.total, self.done, self.failed = total, done, 0
        self.label = f"{label} " if label else ""
        self.start_done, self.start = done, time.perf_counter()
        self.stream, self.enabled = stream, enabled
        self.tty = enabled and hasattr(stream, "isatty") and stream.isatty()
        self._last = 0.0

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += failed
        now = time.perf_counter()
        if self.enabled and (self.tty or now - self._last > 2.0 or self.done == self.total):
            self._last = now
            self.stream.write(("\r" if self.tty else "") + self.line() + ("" if self.tty else "\n"))
            self.stream.flush()

    def line(self) -> str:
        elapsed = time.perf_counter() - self.start
        new = self.done - self.start_done
        rate = new / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 30
        filled = int(width * self.done / self.total) if self.total else width
        eta_s = "--:--" if not math.isfinite(eta) else f"{int(eta) // 60:02d}:{int(eta) % 60:02d}"
        return (f"{self.label}[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} runs"
                f"  {self.failed} failed  ETA {eta_s}")

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


@dataclass
class SweepResult:
    out_dir: Path
    n_total: int
    n_done: int
    n_failed: int
    n_skipped: int
    interrupted: bool
    wall_time_s: float


class Sweep:
    def __init__(self, scenario: str | Path, grids: list[tuple[str, list]], *, seeds: int = 1,
                 out_dir: str | Path, workers: int | None = None, scheduler: str | None = None,
                 resume: bool = False, overrides: list[str] | tuple = (), fmu_dir: Path | None = None,
                 max_wall_time: float | None = None, keep_results: bool = False,
                 progress: bool = True, plot: str | None = "rmse_tracking", client=None,
                 label: str = "", plot_axis: str | None = None, batch: int | None = None):

        if seeds < 1:
            raise SweepError(f"--seeds {seeds}: expected an integer >= 1")
        if workers is not None and workers < 1:
            raise SweepError(f"--workers {workers}: expected an integer >= 1")
        if workers is not None and scheduler:
            raise SweepError("--workers and --scheduler exclude each other")
        self.scenario_arg, self.grids = scenario, grids
        self.overrides = list(overrides)
        self.base = load(scenario, self.overrides)          # a bad base scenario stops here
        for key, values in grids:                            # and so does a bad grid key
            load(scenario, self.overrides + [f"{key}={json.dumps(values[0])}"])
        self.seeds = [self.base.seed + i for i in range(seeds)]
        self.points = plan(grids, self.seeds)
        self.out_dir = Path(out_dir)
        self.workers, self.scheduler = workers, scheduler
        self.resume, self.keep_results = resume, keep_results
        self._fmu_dir_arg = Path(fmu_dir) if fmu_dir else None
        self.fmu_dir = self.fmu_dir_of(self.base.fmu_kind)
        self.max_wall_time, self.progress, self.plot = max_wall_time, progress, plot
        keys = [k for k, _ in grids]
        if plot_axis is not None and plot_axis not in keys:
            raise SweepError(f"--plot-axis {plot_axis!r}: expected one of the grid keys {keys}")
        self.plot_axis = plot_axis or (keys[0] if keys else None)
        self.client = client                 # an existing dask Client (kept open), or None
        if batch is not None and (not isinstance(batch, int) or batch < 1):
            raise SweepError(f"batch = {batch!r}: expected an integer >= 1 (runs per task)")
        self.batch = batch                   # runs per task (None: about 4 tasks per worker)
        self.label = label
        self.columns = ["run_id"] + [k for k, _ in grids] + ["seed", "status", "error", *METRIC_KEYS,
                                                              "worker", "fmu_loads", "run_wall_s"]

    def fmu_dir_of(self, kind: str) -> Path:
        """The folder of the bundled FMUs of ``kind`` (``--fmu-dir``, else the default)."""
        from .paths import default_fmu_dir

        return self._fmu_dir_arg or default_fmu_dir(kind)

    # .......................................................................... files
    @property
    def sweep_csv(self) -> Path:
        return self.out_dir / "sweep.csv"

    def _meta(self) -> dict:
        return {"scenario": str(self.base.file), "overrides": self.overrides,
                "grids": [[k, v] for k, v in self.grids], "seeds": self.seeds,
                "columns": self.columns}

    def _prepare_files(self) -> set[str]:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        meta_path = self.out_dir / "sweep.json"
        done: set[str] = set()
        if self.sweep_csv.exists() and self.resume:
            old = json.loads(meta_path.read_text()) if meta_path.exists() else None
            if old is None or old.get("columns") != self.columns or old.get("scenario") != str(self.base.file):
                raise SweepError(f"{self.sweep_csv}: --resume of a different sweep (scenario or grid"
                                 " keys differ); use another --out")
            with open(self.sweep_csv, newline="") as f:
                done = {row["run_id"] for row in csv.DictReader(f)}
        elif self.sweep_csv.exists():
            raise SweepError(f"{self.sweep_csv} exists: use --resume to continue it or another --out")
        else:
            with open(self.sweep_csv, "w", newline="") as f:
                csv.writer(f).writerow(self.columns)
        meta_path.write_text(json.dumps(self._meta(), indent=1) + "\n")
        return done

    def _append(self, rows: list[dict]) -> None:
        with open(self.sweep_csv, "a", newline="") as f:
            w = csv.writer(f)
            for row in rows:
                w.writerow(["" if row.get(c) is None else row.get(c) for c in self.columns])

    # .......................................................................... specs
    def _specs(self, points: list[Point]):
        """Run specs and the files they need; points whose scenario is invalid become rows
        (``failed``: (row, point) pairs)."""
        from .system import BUNDLED_FMUS
        from .paths import ensure_built

        specs, assets, failed = [], {}, []
        ensured: set[str] = set()
        read: dict[str, tuple[str, bytes]] = {}         # each file read and hashed once
        for p in points:
            grid_values = dict(p.grid)
            try:
                sc = load(self.scenario_arg, self.overrides + p.overrides)
            except ScenarioError as exc:
                failed.append(({"run_id": p.run_id, **grid_values, "seed": p.seed, "status": "failed",
                                "error": f"ScenarioError: {exc}"}, p))
                continue
            fmu_dir = self.fmu_dir_of(sc.fmu_kind)
            if sc.fmu_kind not in ensured and any(i.fmu in BUNDLED_FMUS for i in sc.instances):
                ensure_built(fmu_dir, kind=sc.fmu_kind)
                ensured.add(sc.fmu_kind)
            raw = json.loads(json.dumps(sc.raw))
            refs = {}
            for key, path in _asset_paths(sc, fmu_dir).items():
                try:
                    if str(path) not in read:
                        data = Path(path).read_bytes()
                        read[str(path)] = (hashlib.sha256(data).hexdigest()[:16], data)
                    digest, data = read[str(path)]
                except OSError as exc:
                    failed.append(({"run_id": p.run_id, **grid_values, "seed": p.seed,
                                    "status": "failed", "error": f"{key}: {path}: {exc.strerror}"}, p))
                    break
                assets[digest] = data
                refs[key] = (digest, Path(path).name)
            else:
                specs.append(({"run_id": p.run_id, "raw": json.dumps(raw), "file": str(sc.file),
                               "assets": refs, "max_wall_time": self.max_wall_time,
                               "keep_results": self.keep_results}, p))
        return specs, assets, failed

    # .......................................................................... run
    def _client(self):
        from distributed import Client, LocalCluster

        if self.client is not None:
            return self.client, None
        if self.scheduler:
            return Client(self.scheduler, timeout="20s"), None
        import dask

        n = self.workers or os.cpu_count() or 1
        # no statistical profiler in the workers: its thread samples every stack every 10 ms,
        # taking the GIL from the run (nothing here reads its profiles)
        with dask.config.set({"distributed.worker.profile.enabled": False}):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=40)
        return Client(cluster), cluster

    @staticmethod
    def _ship(client, assets: dict[str, bytes]) -> dict:
        """Send each file to every worker once per client: futures are kept on the client and
        reused by later sweeps (re-scattering the same keys while the previous futures were
        being released made dask's replication spin for ever)."""
        cache = getattr(client, "_emc_cosim_assets", None)
        if cache is None:
            cache = {}
            client._emc_cosim_assets = cache
        missing = [d for d in assets if d not in cache]
        if missing:
            futures = client.scatter([assets[d] for d in missing], broadcast=True, hash=False)
            cache.update(zip(missing, futures))
        return cache

    def _submit_and_collect(self, client, todo: list[Point], progress, counts: dict) -> None:
        """Batches of points submitted as soon as each is prepared (the workers start while the
        client prepares the rest), their rows recorded as they finish."""
        from distributed import as_completed

        size = self.batch or _batch_size(len(todo), client)
        by_key, submitted = {}, []
        try:
            for k in range(0, len(todo), size):
                specs, assets, failed = self._specs(todo[k:k + size])
                for row, point in failed:
                    self._record(row, point, progress, counts)
                if not specs:
                    continue
                shipped = self._ship(client, assets)
                needed = {d: shipped[d] for spec, _ in specs for d, _ in spec["assets"].values()}
                first = specs[0][0]["run_id"]
                fut = client.submit(run_points, [spec for spec, _ in specs], needed, pure=False,
                                    key=f"runs-{hashlib.sha1(first.encode()).hexdigest()[:12]}"
                                        f"-{len(specs)}-{time.time_ns()}")
                by_key[fut.key] = [point for _, point in specs]
                submitted.append(fut)
            for fut in as_completed(submitted):
                points = by_key[fut.key]
                try:
                    rows = fut.result()
                except Exception as exc:          # the worker died, say
                    rows = [{"run_id": point.run_id, "status": "failed",
                             "error": f"{type(exc).__name__}: {exc}"} for point in points]
                for row, point in zip(rows, points):
                    self._record(row, point, progress, counts)
        except KeyboardInterrupt:
            for fut in submitted:
                fut.cancel()
            raise

    def _record(self, row: dict, point: Point, progress, counts: dict) -> None:
        """One finished run: its row in sweep.csv (and its results.csv if kept)."""
        row.update(dict(point.grid))
        row["seed"] = point.seed
        results_csv = row.pop("_results_csv", None)
        if results_csv is not None:
            run_dir = self.out_dir / "runs" / hashlib.sha1(point.run_id.encode()).hexdigest()[:12]
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / "results.csv").write_text(results_csv)
            (run_dir / "run_id.txt").write_text(point.run_id + "\n")
        self._append([row])
        bad = row.get("status") != "ok"
        progress.update(bad)
        counts["done"] += 1
        counts["failed"] += bad

    def run(self) -> SweepResult:
        start = time.perf_counter()
        done_ids = self._prepare_files()
        todo = [p for p in self.points if p.run_id not in done_ids]
        progress = Progress(len(self.points), done=len(self.points) - len(todo),
                            enabled=self.progress, label=self.label)
        counts = {"done": 0, "failed": 0}
        interrupted = False
        if todo:
            client, cluster = self._client()
            try:
                self._submit_and_collect(client, todo, progress, counts)
            except KeyboardInterrupt:
                interrupted = True
            finally:
                progress.close()
                if client is not self.client:
                    client.close()
                if cluster is not None:
                    cluster.close()
        n_done, n_failed = counts["done"], counts["failed"]
        write_summary(self.sweep_csv, self.out_dir / "summary.csv", [k for k, _ in self.grids])
        if self.plot and self.grids:
            try:
                plot_metric(self.out_dir / "summary.csv", self.plot, self.plot_axis,
                            [k for k, _ in self.grids], self.out_dir / f"sweep_{self.plot}.png")
            except (KeyError, ValueError) as exc:
                print(f"emc-cosim sweep: no plot: {exc}", file=sys.stderr)
        return SweepResult(self.out_dir, len(self.points), n_done, n_failed,
                           len(self.points) - len(todo), interrupted, time.perf_counter() - start)


def _batch_size(n_runs: int, client) -> int:
    """Runs per task: about four tasks per worker thread (load balance), at most 16 runs."""
    threads = max(1, sum(client.nthreads().values()))
    return max(1, min(16, math.ceil(n_runs / (4 * threads))))
