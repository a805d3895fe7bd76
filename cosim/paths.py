"""Where the bundled FMUs live, and building them when they are missing or stale."""

from __future__ import annotations

import os
from pathlib import Path

from emc_fmu.build import FMU_NAMES, build, is_stale

PROJECT_FMU_DIR = Path(__file__).resolve().parents[1] / "fmus"


def default_fmu_dir() -> Path:
    """``$EMC_COSIM_FMU_DIR``, else the project's ``fmus/`` (a source checkout), else a cache."""
    env = os.environ.get("EMC_COSIM_FMU_DIR")
    if env:
        return Path(env)
    if PROJECT_FMU_DIR.is_dir() and os.access(PROJECT_FMU_DIR, os.W_OK):
        return PROJECT_FMU_DIR
    return Path.home() / ".cache" / "emc-cosim" / "fmus"


def ensure_built(fmu_dir: Path, names=FMU_NAMES) -> list[str]:
    """Build the bundled FMUs into ``fmu_dir`` if any of ``names`` is missing or stale;
    return the names that were (re)built."""
    fmu_dir = Path(fmu_dir)
    stale = [n for n in names if is_stale(fmu_dir / f"{n}.fmu")]
    if stale:
        build(fmu_dir)
        return list(FMU_NAMES)
    return []
