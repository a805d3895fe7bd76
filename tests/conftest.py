"""Shared fixtures: the FMUs, built once per test session from the working tree.

``fmus_dir`` holds the pythonfmu kind (with the status shim), ``native_fmus_dir`` the native
kind (C); ``kind_fmus_dir`` is parametrized over both, for the tests that every FMU of either
kind must pass (one suite, run on both kinds)."""

from __future__ import annotations

import pytest

from emc_fmu.build import build

KINDS = ("python", "native")


@pytest.fixture(scope="session")
def fmus_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    build(out, shim="on")    # the tests need the status shim: fail loudly without a compiler
    return out


@pytest.fixture(scope="session")
def native_fmus_dir(tmp_path_factory):
    """The four native FMUs, with the win64 and darwin64 binaries when Zig is installed."""
    from emc_fmu.build import FMU_NAMES
    from emc_fmu.native.build import build_native

    out = tmp_path_factory.mktemp("native_fmus")
    build_native(out, FMU_NAMES, cross="auto")
    return out


@pytest.fixture(params=KINDS, scope="session")
def fmu_kind(request):
    return request.param


@pytest.fixture(scope="session")
def kind_fmus_dir(fmu_kind, request):
    """The FMUs of the kind under test (python or native)."""
    return request.getfixturevalue("fmus_dir" if fmu_kind == "python" else "native_fmus_dir")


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
