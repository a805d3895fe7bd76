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
