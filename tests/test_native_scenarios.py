"""Every bundled scenario gives the same metrics on the native FMUs as on the pythonfmu FMUs."""

from __future__ import annotations

import math

import pytest

from cosim.master import run_scenario
from cosim.scenario import bundled, load

NUMBERS = (int, float)


@pytest.mark.parametrize("name", sorted(bundled()))
def test_a_bundled_scenario_has_the_same_metrics_on_both_kinds(name, fmus_dir, native_fmus_dir,
                                                                tmp_path):
    results = {}
    for kind, d in (("python", fmus_dir), ("native", native_fmus_dir)):
        sc = load(name, [f"master.fmu_kind={kind}"])
        results[kind] = run_scenario(sc, tmp_path / kind, fmu_dir=d, plots=False, build=False)
        assert results[kind].status == "ok", results[kind].error
        assert results[kind].metrics["fmu_kind"] == kind
    py, nat = results["python"].metrics, results["native"].metrics
    compared = 0
    for key, value in py.items():
        if key in ("wall_time_s", "loop_wall_s", "fmu_kind") or not isinstance(value, NUMBERS):
            continue
        other = nat[key]
        if isinstance(value, float) and math.isnan(value):
            assert math.isnan(other), key
        else:
            assert other == pytest.approx(value, rel=1e-9, abs=1e-12), key
        compared += 1
    assert compared >= 5 and py["n_steps"] > 100
    # and the recorded trajectories are the same, value for value
    assert (tmp_path / "native" / "results.csv").read_bytes() == \
        (tmp_path / "python" / "results.csv").read_bytes()
