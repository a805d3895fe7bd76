"""Where the bundled FMUs live, and building them when they are missing or stale."""

from __future__ import annotations

import os
from pathlib import Path

from emc_fmu.build import FMU_NAMES, KINDS, BuildError, build_kind, is_stale

PROJECT_FMU_DIR = Path(__file__).resolve().parents[1] / "fmus"
FMU_KINDS = KINDS          # 'python' (pythonfmu, the default) and 'native' (C)


def _check_kind(kind: str) -> str:
    if kind not in FMU_KINDS:
        raise BuildError(f"fmu kind = {kind!r}: expected one of {FMU_KINDS}")
    return kind


def default_fmu_dir(kind: str = "python") -> Path:
    """Where the bundled FMUs of ``kind`` are: ``$EMC_COSIM_FMU_DIR``, else the project's
    ``fmus/`` (a source checkout), else a cache; the native kind in its ``native/`` folder."""
    sub = () if _check_kind(kind) == "python" else ("native",)
    env = os.environ.get("EMC_COSIM_FMU_DIR")
    if env:
        return Path(env, *sub)
    if PROJECT_FMU_DIR.is_dir() and os.access(PROJECT_FMU_DIR, os.W_OK):
        return PROJECT_FMU_DIR.joinpath(*sub)
    return Path.home().joinpath(".cache", "emc-cosim", "fmus", *sub)


def ensure_built(fmu_dir: Path, names=FMU_NAMES, kind: str = "python") -> list[str]:
    """Build the bundled FMUs of ``kind`` into ``fmu_dir`` if any of ``names`` is missing or
    stale; return the names that were (re)built."""
    fmu_dir = Path(fmu_dir)
    stale = [n for n in names if is_stale(fmu_dir / f"{n}.fmu", _check_kind(kind))]
    if stale:
        build_kind(kind, fmu_dir)
        return list(FMU_NAMES)
    return []
