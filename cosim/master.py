"""The co-simulation master: steps FMUs at irregular communication intervals with a network
model between them (DESIGN.md §6). ``run_scenario(scenario, out_dir)`` is the whole API.

A run has two phases, kept apart:

* **set-up**: :class:`~cosim.system.System` loads and checks the FMUs, and
  :func:`~cosim.plan.compile_plan` compiles, once, what every step does (plain data);
* **execution**: the timing model gives the communication points and each networked link its
  losses and delays a block at a time (``cosim.timing``, ``cosim.network``), the loop of
  ``cosim.loop`` steps the FMUs over each block (Gauss-Seidel, the default, or Jacobi; see
  there for their semantics), and the observers of ``cosim.observers`` take the block's rows
  (results files, metrics, progress). Memory is one block's worth whatever the duration.

Network (``cosim.network``): a lost measurement reaches the controller as ``valid = false``
with its value input holding the last delivery; a lost command leaves the actuator holding its
last one; a delayed command arriving inside an interval is a communication point inserted for
that plant alone (its ``substep_flag`` input, e.g. DCMotor's ``sample``, is false on the
inserted sub-step so the encoder reads over the whole sampling interval).

Results go to ``results.csv`` (one row per communication point, values at t_k: controller
outputs computed at t_k, plant outputs at t_k, inputs held over [t_k, t_{k+1})), metrics to
``metrics.json``. A failure stops the run with every row before it on disk.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from array import array
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from .fmu import FMUError
from .binding import NonFiniteOutput, Run
from .loop import gauss_seidel, jacobi
from .network import Link
from .observers import Metrics, Progress, Results, ResultsError
from .plan import Plan, compile_plan
from .recorder import write_json
from .reference import make_signal
from .scenario import Scenario, ScenarioError
from .system import BUNDLED_FMUS, System
from .timing import CHUNK, TimingError, timing_model

__all__ = ["run_scenario", "RunResult", "Master", "RunError", "NonFiniteOutput", "BUNDLED_FMUS"]
FLUSH_EVERY_S = 1.0              # at most this much of a run's rows is ever in memory only


class RunError(RuntimeError):
    """The run stopped: ``where`` says at which time, the results before it are on disk."""


@dataclass
class RunResult:
    status: str                    # ok | failed | timeout | interrupted
    out_dir: Path
    metrics: dict
    error: str | None = None
    rebuilt: list = field(default_factory=list)


class _Timeout(Exception):
    def __init__(self, message: str, t: float):
        super().__init__(message)
        self.time = t


class Master:
    """Runs one scenario: ``run()`` writes the results and returns a :class:`RunResult`."""

    def __init__(self, scenario: Scenario, out_dir: Path, *, fmu_dir: Path | None = None,
                 plots: bool | None = None, max_wall_time: float | None = None,
                 fmu_loader=None, build: bool = True, max_discard_retries: int = 8,
                 hard_timeout: bool = False, hard_grace_s: float = 2.0, progress: bool = False,
                 chunk: int = CHUNK, record: bool = True):
        """``max_wall_time`` (s) stops the run between two steps once exceeded. With
        ``hard_timeout`` a watchdog also ends the *process* ``hard_grace_s`` later if an FMU
        call never returns (results flushed, metrics.json written, exit status 124): for
        command-line runs, where a hung FMU must not hang the tool. ``fmu_loader(path)`` supplies
        (cached) FMU files, ``build = False`` never (re)builds the bundled FMUs (sweeps);
        ``progress`` prints how far the run is; ``chunk``: steps per block; ``record = False``
        writes no results file (metrics only: what a sweep keeps)."""
        self.scenario = scenario
        self.out_dir = Path(out_dir)
        self.fmu_dir, self.fmu_loader, self.build = fmu_dir, fmu_loader, build
        self.plots = scenario.plots["enabled"] if plots is None else plots
        self.max_wall_time, self.hard_timeout, self.hard_grace_s = max_wall_time, hard_timeout, hard_grace_s
        self.max_discard_retries, self.progress, self.chunk = max_discard_retries, progress, chunk
        self.record = record
        self.loop_wall_s: float | None = None
        self.n_steps = 0                  # steps delivered to the observers
        self._pending = array("d")
        self._n_columns = 1

    @property
    def steps_made(self) -> int:
        """Steps made so far: delivered to the observers or about to be."""
        return self.n_steps + len(self._pending) // self._n_columns

    # .................................................................. set-up
    def _blocks(self, seed):
        try:
            blocks = timing_model(self.scenario.timing, seed).chunks(self.scenario.duration, self.chunk)
            return blocks, next(blocks)
        except TimingError as exc:
            raise ScenarioError(self.scenario.file, "timing", str(exc)) from None

    def _set_up(self, system: System) -> tuple[Plan, Run, object, np.ndarray]:
        sc = self.scenario
        seeds = np.random.SeedSequence(sc.seed).spawn(2 + len(sc.connections))
        blocks, first = self._blocks(seeds[0])
        plan = compile_plan(sc, {name: f.variables for name, f in system.file_of.items()})
        network = {k: Link(sc.network[c.link], seeds[2 + k])
                   for k, c in enumerate(sc.connections) if c.link}
        signals = [(make_signal(s), slots) for s, slots in plan.signals]
        try:
            system.instantiate(float(first[0]))
        except FMUError as exc:     # a parameter out of range, a failing instantiation: no run
            raise ScenarioError(sc.file, "instances", f"set-up failed: {exc}") from None
        run = Run(plan, system.slaves, network, signals, max_discard_retries=self.max_discard_retries)
        return plan, run, blocks, first

    def _observers(self, plan: Plan) -> tuple[Results, Metrics, list]:
        sc, out = self.scenario, self.out_dir
        opts = sc.results
        chosen = None
        if opts["variables"]:
            missing = [v for v in opts["variables"] if v not in plan.columns]
            if missing:
                raise ScenarioError(sc.file, "output.variables", f"{missing[0]}: not a column of this"
                                    f" run (expected one of {', '.join(plan.columns[2:])})")
            chosen = [0, 1] + [plan.columns.index(v) for v in dict.fromkeys(opts["variables"])]
        try:
            out.mkdir(parents=True, exist_ok=True)
            for stale in ("results.csv", "results.npy", "metrics.json"):
                (out / stale).unlink(missing_ok=True)
            if self.record:
                write_json(out / "scenario.json", {"file": str(sc.file), **sc.raw})
        except OSError as exc:
            raise ResultsError(f"{out}: the output folder cannot be written ({exc.strerror})") from None
        self._n_columns = len(plan.columns)
        results = Results(out, list(plan.columns), formats=opts["formats"] if self.record else (),
                          every=opts["every"], chosen=chosen)
        metrics = Metrics(list(plan.columns), sc.metrics, valid_flag_of=dict(plan.flag_of_error))
        watchers = [results, metrics] + ([Progress(sc.name, sc.duration)] if self.progress else [])
        return results, metrics, watchers

    # .................................................................. run
    def run(self) -> RunResult:
        sc = self.scenario
        wall0 = time.perf_counter()
        system = System(sc, self.fmu_dir, fmu_loader=self.fmu_loader, build=self.build)
        try:
            plan, run, blocks, first = self._set_up(system)
        except BaseException:
            system.close()
            raise
        status, error, where = "ok", None, None
        results = metrics = None
        try:
            results, metrics, watchers = self._observers(plan)
            self._pending = array("d")        # rows made, not yet delivered, end to end
            watchdog = self._watchdog(results, metrics, watchers, run, wall0)
            loop0 = time.perf_counter()
            try:
                self._execute(run, blocks, first, watchers, wall0)
            finally:
                self.loop_wall_s = time.perf_counter() - loop0
                if watchdog is not None:
                    watchdog.cancel()
        except FMICallException as exc:
            status, error, where = "failed", str(run.failure(exc)), run.t
        except FMUError as exc:
            status, error, where = "failed", str(exc), exc.time
        except _Timeout as exc:
            status, error, where = "timeout", str(exc), exc.time
        except KeyboardInterrupt:
            status, error, where = "interrupted", "interrupted (Ctrl-C)", run.t
        finally:
            try:
                if results is not None:
                    self._deliver(watchers)
                    results.close()
            except ResultsError as exc:
                status, error, where = "failed", str(exc), run.t
            system.close()
        return self._finish(sc, run, metrics, results, status, error, where, wall0, system)

    def _execute(self, run: Run, blocks, first, watchers, wall0: float) -> None:
        """Every block of communication points through the loop, rows to the observers at
        least every second."""
        step = gauss_seidel if run.plan.gauss_seidel else jacobi
        clock, limit = time.perf_counter, self.max_wall_time
        run.start(float(first[0]))
        end_of_run = wall0 + limit if limit is not None else float("inf")
        block = first
        while block is not None:
            run.draw_network(block[:-1])
            times, k = block.tolist(), 0
            signals = run.sample_signals(times[:-1])
            while k < len(times) - 1:
                deadline = min(clock() + FLUSH_EVERY_S, end_of_run)
                now = [(s, values[k:]) for s, values in signals] if k else signals
                k += step(run, times[k:], now, self._pending, clock, deadline)
                self._deliver(watchers)
                if clock() > end_of_run:
                    t = times[k]
                    raise _Timeout(f"wall-clock limit of {limit:g} s reached at t = {t:.6g} s", t)
            block = next(blocks, None)

    def _deliver(self, watchers) -> None:
        """The rows made since the last delivery, to every observer."""
        rows = self._pending
        if not rows:
            return
        self._pending = array("d")
        block = np.frombuffer(rows, dtype=float).reshape(-1, self._n_columns)
        for w in watchers:
            w.observe(block, self.n_steps)
        self.n_steps += len(block)

    def _finish(self, sc, run, metrics, results, status, error, where, wall0, system) -> RunResult:
        result = metrics.result() if metrics is not None else {}
        result.update({
            "n_lost": sum(run.n_lost.values()),
            "n_lost_sensor": run.n_lost["sensor"],
            "n_lost_actuator": run.n_lost["actuator"],
            "n_discard_retries": run.n_discard_retries,
            "wall_time_s": time.perf_counter() - wall0,
            "loop_wall_s": self.loop_wall_s,
            "status": status,
            "scenario": sc.name,
            "seed": sc.seed,
            "fmu_kind": sc.fmu_kind,
        })
        if error:
            result["error"] = error
            result["stopped_at_s"] = where
        write_json(self.out_dir / "metrics.json", result)
        complete_csv = "csv" in sc.results["formats"] and sc.results["variables"] is None
        if self.plots and results is not None and results.n_rows > 1 and complete_csv:
            from .plots import plot_run
            plot_run(self.out_dir, sc, list(run.plan.columns))
        return RunResult(status, self.out_dir, result, error, system.rebuilt)

    def _watchdog(self, results, metrics, watchers, run: Run, wall0: float):
        """With ``hard_timeout``: a timer that, if an FMU call never returns, writes what there
        is and ends the process (status 124)."""
        if not (self.hard_timeout and self.max_wall_time):
            return None

        def fire():
            try:
                t = run.t
                self._deliver(watchers)
                results.close(timeout=10.0)
                write_json(self.out_dir / "metrics.json", {
                    "status": "timeout", "n_steps": metrics.n_steps, "stopped_at_s": t,
                    "wall_time_s": time.perf_counter() - wall0, "scenario": self.scenario.name,
                    "error": f"wall-clock limit of {self.max_wall_time:g} s: an FMU call at t = {t} s"
                             f" did not return within {self.hard_grace_s:g} s more; process stopped"})
                print(f"emc-cosim: run stopped: wall-clock limit of {self.max_wall_time:g} s, an FMU call"
                      f" at t = {t} s did not return; the results up to there are in"
                      f" {self.out_dir}/results.csv", file=sys.stderr, flush=True)
            except BaseException:            # say why, then stop all the same
                import traceback
                traceback.print_exc()
            finally:
                os._exit(124)

        timer = threading.Timer(self.max_wall_time + self.hard_grace_s - (time.perf_counter() - wall0), fire)
        timer.daemon = True
        timer.start()
        return timer


def run_scenario(scenario: Scenario, out_dir: Path, **kwargs) -> RunResult:
    """Run ``scenario``, writing results.csv, metrics.json (and figures) into ``out_dir``;
    keyword options as for :class:`Master`."""
    return Master(scenario, out_dir, **kwargs).run()
