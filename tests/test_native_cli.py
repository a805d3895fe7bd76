"""The two kinds from the command line: ``emc-fmu build --kind``, ``emc-cosim run --fmu-kind``,
``master.fmu_kind`` in scenarios, and a sweep over both kinds."""

from __future__ import annotations

import csv
import json
import shutil
import zipfile

import pytest

from cosim import paths
from cosim.cli import main as cosim_main
from cosim.scenario import ScenarioError, load
from cosim.sweep import Sweep
from emc_fmu.build import BuildError, build_info, build_kind, main as fmu_main
from emc_fmu.native import toolchain


def test_build_kind_native_writes_native_fmus(tmp_path, capsys):
    assert fmu_main(["build", "--kind", "native", "--out", str(tmp_path), "--only", "PIController",
                     "--cross", "off"]) == 0
    fmu = tmp_path / "PIController.fmu"
    info = build_info(fmu)
    assert (info["kind"], info["platforms"]) == ("native", ["linux64"])
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
    assert "binaries/linux64/PIController.so" in names
    assert not any(n.startswith("resources/emc_fmu_") and n.endswith(".py") for n in names)
    assert "native" in capsys.readouterr().out


def test_build_kind_all_puts_the_native_kind_in_native(tmp_path):
    paths_built = build_kind("all", tmp_path, ("DCMotor",), cross="off")
    assert paths_built == [tmp_path / "DCMotor.fmu", tmp_path / "native" / "DCMotor.fmu"]
    assert build_info(paths_built[0])["kind"] == "python"
    assert build_info(paths_built[1])["kind"] == "native"
    with pytest.raises(BuildError, match="kind = 'rust'"):
        build_kind("rust", tmp_path)


def test_without_zig_the_build_names_the_platforms_it_left_out(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(toolchain, "zig_compiler", lambda: None)
    assert fmu_main(["build", "--kind", "native", "--out", str(tmp_path / "a"), "--only",
                     "PIController"]) == 0
    err = capsys.readouterr().err
    assert "emc-fmu: warning: native FMUs built without win64, darwin64 binaries" in err
    assert "pip install ziglang" in err
    assert build_info(tmp_path / "a" / "PIController.fmu")["platforms"] == ["linux64"]
    assert fmu_main(["build", "--kind", "native", "--out", str(tmp_path / "b"), "--only",
                     "PIController", "--cross", "on"]) == 1
    assert "emc-fmu: error: cannot cross-compile: win64: no compiler for win64" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_without_any_c_compiler_the_native_build_is_a_clear_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(toolchain, "zig_compiler", lambda: None)
    monkeypatch.setattr(toolchain, "host_compiler", lambda: None)
    assert fmu_main(["build", "--kind", "native", "--out", str(tmp_path), "--only", "DCMotor"]) == 1
    assert "cannot build linux64: no compiler for linux64: install a C compiler" in capsys.readouterr().err


def test_a_broken_c_compiler_is_named_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CC", "false")
    assert fmu_main(["build", "--kind", "native", "--out", str(tmp_path / "x"), "--only", "DCMotor",
                     "--cross", "off"]) == 1
    assert "compiling DCMotor.so for linux64 failed" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_run_fmu_kind_native_and_the_scenario_key(tmp_path, native_fmus_dir, capsys):
    out = tmp_path / "run"
    assert cosim_main(["run", "motor_emc", "--fmu-kind", "native", "--fmu-dir", str(native_fmus_dir),
                       "--out", str(out), "--set", "duration=2", "--no-plots"]) == 0
    assert json.loads((out / "metrics.json").read_text())["fmu_kind"] == "native"
    assert load("motor_emc", ["master.fmu_kind=native"]).fmu_kind == "native"
    assert load("motor_emc").fmu_kind == "python"
    with pytest.raises(ScenarioError, match="master.fmu_kind: expected one of python, native; got 'c'"):
        load("motor_emc", ["master.fmu_kind=c"])


def test_each_kind_has_its_default_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("EMC_COSIM_FMU_DIR", str(tmp_path))
    assert paths.default_fmu_dir() == tmp_path
    assert paths.default_fmu_dir("native") == tmp_path / "native"
    with pytest.raises(BuildError, match="fmu kind = 'c'"):
        paths.default_fmu_dir("c")


def test_ensure_built_builds_the_kind_it_is_asked_for(tmp_path, monkeypatch):
    monkeypatch.setattr(toolchain, "zig_compiler", lambda: None)   # linux64 only: quick
    with pytest.warns(UserWarning, match="without win64, darwin64"):
        assert paths.ensure_built(tmp_path, ("PIController",), kind="native")
    assert build_info(tmp_path / "PIController.fmu")["kind"] == "native"
    assert paths.ensure_built(tmp_path, ("PIController",), kind="native") == []   # up to date


def test_a_sweep_over_both_kinds(tmp_path, fmus_dir, native_fmus_dir, monkeypatch):
    """A grid over master.fmu_kind compares the kinds in one sweep (same numbers)."""
    (tmp_path / "native").mkdir()
    for name in ("EMCController", "DCMotor"):
        shutil.copy(fmus_dir / f"{name}.fmu", tmp_path / f"{name}.fmu")
        shutil.copy(native_fmus_dir / f"{name}.fmu", tmp_path / "native" / f"{name}.fmu")
    monkeypatch.setenv("EMC_COSIM_FMU_DIR", str(tmp_path))     # each kind's default folder
    result = Sweep("motor_emc", [("master.fmu_kind", ["python", "native"])], out_dir=tmp_path / "sw",
                   workers=1, overrides=["duration=2"], progress=False, plot=None).run()
    assert result.n_done == 2 and result.n_failed == 0
    with open(tmp_path / "sw" / "sweep.csv", newline="") as f:
        rows = {r["master.fmu_kind"]: r for r in csv.DictReader(f)}
    assert rows["python"]["rmse_tracking"] == rows["native"]["rmse_tracking"] != ""


def test_the_report_passes_the_kind_to_every_run(tmp_path):
    from cosim.report import Report

    assert "master.fmu_kind=native" in Report(tmp_path, fmu_kind="native")._duration("motor_emc")
    assert "master.fmu_kind=native" in Report(tmp_path, fmu_kind="native")._duration("robot_path_emc")
    assert not any("fmu_kind" in o for o in Report(tmp_path)._duration("motor_emc"))
    with pytest.raises(SystemExit):                      # argparse refuses another kind
        cosim_main(["report", "--fmu-kind", "rust"])
