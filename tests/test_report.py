"""The experiments report: fast versions assert the qualitative results; the table is built from
the runs just made."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from cosim.analysis import controller_eigenvalues, designed_eigenvalues, pose_errors, reference_pose
from cosim.report import RESOLUTION, ReportConfig, run_report
from emc_fmu import EMCParams


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory, fmus_dir):
    out = tmp_path_factory.mktemp("report")
    summary = run_report(out, quick=True, workers=2, fmu_dir=fmus_dir, progress=False)
    return out, summary


def test_emc_beats_pi_at_10_to_150_ms(quick_report):
    _, s = quick_report
    assert s["rmse_emc"] < s["rmse_pi"]
    assert s["rmse_ratio"] == pytest.approx(s["rmse_emc"] / s["rmse_pi"])
    assert s["rmse_emc_delay"] < s["rmse_pi_delay"]


def test_model_error_within_the_encoder_resolution_at_10_to_30_ms(quick_report):
    _, s = quick_report
    assert s["em_rms_nominal"]["mean"] < RESOLUTION
    assert s["em_max_nominal"]["mean"] < RESOLUTION
    assert s["em_within_fraction_nominal"]["mean"] == 1.0


def test_euler_degrades_with_ts_max_while_exact_holds_further(quick_report):
    _, s = quick_report
    assert s["critical_tmax_euler"] < s["critical_tmax_exact"]
    em = s["critical_em_rms"]
    assert em["euler"]["0.3"]["mean"] > RESOLUTION > em["exact"]["0.3"]["mean"]
    assert em["euler"]["0.05"]["mean"] < RESOLUTION                 # fine at short intervals
    assert s["loop_unstable_from_s_euler"] < 0.1 and s["loop_unstable_from_s_exact"] is None


def test_beyond_the_paper_numbers_are_there(quick_report):
    _, s = quick_report
    assert s["rmse_emc_loss_bernoulli30"] < s["rmse_pi_loss_bernoulli30"]
    assert 0.1 < s["lost_fraction_bernoulli30"] < 0.5
    assert s["rmse_emc_delay30ms"] > 0
    assert 0 < s["pose_rms_emc_square"] < 0.1 and 0 < s["pose_rms_pi_square"] < 0.2


def test_report_files(quick_report):
    out, s = quick_report
    on_disk = json.loads((out / "summary.json").read_text())
    for key in ("rmse_emc", "rmse_pi", "rmse_ratio", "critical_tmax_euler", "critical_tmax_exact",
                "rmse_emc_delay", "rmse_pi_delay", "em_rms_nominal", "seeds"):
        assert key in on_disk, key
    assert on_disk["rmse_pi"] == s["rmse_pi"]
    text = (out / "report.md").read_text()
    for name in re.findall(r"\(figures/([^)]+\.png)\)", text):
        assert (out / "figures" / name).stat().st_size > 5000, name
    assert (out / "sweeps" / "emc_vs_pi_pi" / "sweep.csv").exists()


def pi_row(text: str) -> str:
    return next(line for line in text.splitlines() if line.startswith("| RMSE of ȳ − y, PI"))


def test_the_table_is_built_from_the_runs(quick_report, tmp_path, fmus_dir):
    out, s = quick_report
    assert f"{s['rmse_pi']:.3f}" in pi_row((out / "report.md").read_text())
    cfg = ReportConfig(pi_overrides=("instances.ctrl.parameters.Kp=0.3",
                                     "instances.ctrl.parameters.Ki=3.0"))
    other = run_report(tmp_path, quick=True, config=cfg, workers=2, fmu_dir=fmus_dir, progress=False)
    assert abs(other["rmse_pi"] - s["rmse_pi"]) > 0.05
    row = pi_row((tmp_path / "report.md").read_text())
    assert f"{other['rmse_pi']:.3f}" in row and f"{s['rmse_pi']:.3f}" not in row
    assert other["rmse_emc"] == s["rmse_emc"]                  # the EMC runs did not change


def test_controller_eigenvalues_are_the_designed_ones():
    for method in ("euler", "exact"):
        for ts in (0.01, 0.02, 0.15):
            got = controller_eigenvalues(ts, EMCParams(discretization=method))
            want = designed_eigenvalues([ts])
            for name in want:
                np.testing.assert_allclose(np.poly(got[name]), np.poly(want[name][0]), atol=1e-9)


def test_reference_pose_of_a_circle_and_zero_error_on_itself():
    t = np.arange(0, 5, 0.02)
    h = np.full_like(t, 0.02)
    wl, wr = np.full_like(t, 4.0), np.full_like(t, 8.0)
    x, y, th = reference_pose(t, h, wl, wr, 0.033, 0.16)
    v, w = 0.033 * 6.0, 0.033 * 4.0 / 0.16
    np.testing.assert_allclose(th, w * t, rtol=1e-12)
    np.testing.assert_allclose(np.hypot(x, y - v / w), v / w, rtol=1e-9)
    res = {"time": t, "interval": h, "l": wl, "r": wr, "robot.x": x, "robot.y": y, "robot.theta": th}
    e = pose_errors(res, ("l", "r"), 0.033, 0.16)
    assert e["pose_rms_m"] == 0.0 and e["heading_final_rad"] == 0.0
    res["robot.x"] = x + 0.01
    assert pose_errors(res, ("l", "r"), 0.033, 0.16)["pose_rms_m"] == pytest.approx(0.01)
    assert math.isfinite(e["pose_final_m"])
