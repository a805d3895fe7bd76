"""``emc-fmu build`` and ``python -m emc_fmu build``."""

import subprocess
import sys
import zipfile

import pytest

from emc_fmu.build import FMU_NAMES, BuildError, build, main


def test_python_m_emc_fmu_build_writes_the_four_fmus(tmp_path):
    run = subprocess.run([sys.executable, "-m", "emc_fmu", "build", "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in tmp_path.glob("*.fmu")) == sorted(f"{n}.fmu" for n in FMU_NAMES)
    assert "built 4 FMU(s)" in run.stdout
    for name in FMU_NAMES:
        with zipfile.ZipFile(tmp_path / f"{name}.fmu") as z:
            names = z.namelist()
        assert f"binaries/linux64/{name}.so" in names
        assert any(n.startswith("resources/emc_fmu_") and n.endswith("/emc.py") for n in names)
        assert "resources/emc_fmu_build.json" in names


def test_only_builds_the_named_fmus(tmp_path, capsys):
    assert main(["build", "--out", str(tmp_path), "--only", "DCMotor"]) == 0
    assert [p.name for p in tmp_path.glob("*.fmu")] == ["DCMotor.fmu"]
    assert "DCMotor.fmu" in capsys.readouterr().out


def test_unknown_fmu_is_refused(tmp_path):
    with pytest.raises(BuildError, match="unknown FMU 'Motor'"):
        build(tmp_path, ("Motor",))
    with pytest.raises(SystemExit):
        main(["build", "--only", "Motor"])
    assert not list(tmp_path.iterdir())


def test_the_shim_option_of_the_command(tmp_path, capsys, monkeypatch):
    from emc_fmu import statusshim
    from emc_fmu.build import build_info

    assert main(["build", "--out", str(tmp_path / "on"), "--only", "PIController", "--shim", "on"]) == 0
    assert build_info(tmp_path / "on" / "PIController.fmu")["status_shim"] == ["linux64"]
    assert main(["build", "--out", str(tmp_path / "off"), "--only", "PIController", "--shim", "off"]) == 0
    assert build_info(tmp_path / "off" / "PIController.fmu")["status_shim"] == []
    capsys.readouterr()
    monkeypatch.setattr(statusshim, "find_compiler", lambda: None)
    assert main(["build", "--out", str(tmp_path / "auto"), "--only", "PIController"]) == 0
    err = capsys.readouterr().err
    assert "emc-fmu: warning: FMUs built without the status shim: no C compiler found" in err
    assert main(["build", "--out", str(tmp_path / "req"), "--only", "PIController", "--shim", "on"]) == 1
    assert "emc-fmu: error: cannot build the status shim: no C compiler found" in capsys.readouterr().err
    assert not (tmp_path / "req").exists()
