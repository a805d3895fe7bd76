"""Shared fixtures: the FMUs, built once per test session from the working tree."""

from __future__ import annotations

import pytest

from emc_fmu.build import build


@pytest.fixture(scope="session")
def fmus_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    build(out, shim="on")    # the tests need the status shim: fail loudly without a compiler
    return out


@pytest.fixture(scope="session")
def faulty_fmu(tmp_path_factory):
    """tests/fmus/FaultyPlant.py built with pythonfmu (in a subprocess, as it edits sys.path)."""
    import subprocess
    import sys
    from pathlib import Path

    out = tmp_path_factory.mktemp("faulty")
    script = Path(__file__).parent / "fmus" / "FaultyPlant.py"
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(out)],
                   check=True, capture_output=True)
    return out / "FaultyPlant.fmu"


@pytest.fixture(scope="session")
def error_plant(tmp_path_factory):
    """tests/fmus/c/errorplant.c compiled into ErrorPlant.fmu (a C FMU: real fmi2Error, Discard
    with fmi2LastSuccessfulTime, a GUID check)."""
    from tests.fmus.c.build import build_error_plant

    return build_error_plant(tmp_path_factory.mktemp("errorplant"))
