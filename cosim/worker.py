"""The worker side of a sweep: runs a batch of points on a Dask worker.

Every file a run needs (the FMUs, a replayed timestamp file, CSV signals) arrives as bytes,
is written once per worker process into a private cache folder (by content hash) and reused;
each FMU is extracted and its library loaded once per process and kept for all its runs. A run
never raises: a failure is a row with its error, so a sweep never loses a point.
"""

from __future__ import annotations

import atexit
import ctypes
import json
import os
import shutil
import socket
import tempfile
import time
from pathlib import Path
from typing import Any

from .scenario import validate

METRIC_KEYS = ("rmse_tracking", "rmse_model_error", "max_abs_model_error",
               "frac_model_error_within_resolution", "rms_u_trk", "n_steps", "n_lost",
               "n_lost_sensor", "n_lost_actuator", "mean_interval_s", "min_interval_s",
               "max_interval_s", "t_end", "wall_time_s")


def _set_raw(raw: dict, key: str, value: str) -> None:
    node: Any = raw
    parts = key.split(".")
    for i, part in enumerate(parts[:-1]):
        node = node[int(part)] if isinstance(node, list) else node[part]
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


# ------------------------------------------------------------------------------ the worker side
_CACHE: dict[str, Any] = {"dir": None, "fmus": {}, "libs": [], "loads": 0, "runs": 0}


def _cache_dir() -> Path:
    if _CACHE["dir"] is None:
        _CACHE["dir"] = Path(tempfile.mkdtemp(prefix="emc_cosim_worker_"))
        atexit.register(_cleanup)
    return _CACHE["dir"]


def _cleanup() -> None:
    for f in _CACHE["fmus"].values():
        f.close()
    if _CACHE["dir"] is not None:
        shutil.rmtree(_CACHE["dir"], ignore_errors=True)


def _materialize(digest: str, name: str, data: bytes) -> Path:
    path = _cache_dir() / digest / name
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".part")
        tmp.write_bytes(data)
        tmp.replace(path)
    return path


def _cached_fmu(path: Path):
    """Each FMU once per process: extracted once, its library kept loaded between runs."""
    from fmpy import platform, sharedLibraryExtension

    from .fmu import FMUFile

    key = str(path)
    f = _CACHE["fmus"].get(key)
    if f is None:
        f = FMUFile(path)
        lib = f.unzip_dir / "binaries" / platform / f"{f.model_identifier}{sharedLibraryExtension}"
        _CACHE["libs"].append(ctypes.CDLL(str(lib)))      # never unloaded by freeInstance
        _CACHE["fmus"][key] = f
        _CACHE["loads"] += 1
    return f


def run_points(specs: list[dict], assets: dict[str, bytes]) -> list[dict]:
    """A batch of points, one after the other on one worker (short runs are batched, so that
    the scheduler's cost per task does not weigh on each run)."""
    return [run_point(spec, assets) for spec in specs]


def run_point(spec: dict, assets: dict[str, bytes]) -> dict:
    """Run one point on a worker; never raises: a failure is a row with its error."""
    from .master import Master

    row = {"run_id": spec["run_id"], "status": "failed", "error": ""}
    start = time.perf_counter()
    out_dir = None
    try:
        raw = json.loads(spec["raw"])
        for key, (digest, name) in spec["assets"].items():
            _set_raw(raw, key, str(_materialize(digest, name, assets[digest])))
        scenario = validate(raw, Path(spec["file"]))
        out_dir = Path(tempfile.mkdtemp(prefix="run_", dir=_cache_dir()))
        result = Master(scenario, out_dir, plots=False, max_wall_time=spec.get("max_wall_time"),
                        fmu_loader=_cached_fmu, build=False,
                        record=bool(spec.get("keep_results"))).run()
        row.update({k: result.metrics.get(k) for k in METRIC_KEYS})
        row["status"] = result.status
        row["error"] = result.error or ""
        if spec.get("keep_results"):
            row["_results_csv"] = (out_dir / "results.csv").read_text()
    except Exception as exc:  # a row, never a lost sweep
        row["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        if out_dir is not None:
            shutil.rmtree(out_dir, ignore_errors=True)
    _CACHE["runs"] += 1
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    row["fmu_loads"] = _CACHE["loads"]
    row["run_wall_s"] = time.perf_counter() - start
    return row
