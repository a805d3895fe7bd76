"""Shared fixtures: the FMUs, built once per test session from the working tree."""

from __future__ import annotations

import pytest

from emc_fmu.build import build


@pytest.fixture(scope="session")
def fmus_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    build(out)
    return out
