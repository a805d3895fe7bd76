"""A native FMU as a source FMU: compiled from its sources/ by fmpy's own source-FMU support
(fmpy.build.build_platform_binary, CMake), it gives the same trajectory as its binary."""

from __future__ import annotations

import shutil
import zipfile

import pytest

from cosim.fmu import FMUFile, Slave

fmpy_build = pytest.importorskip("fmpy.build")


def trajectory(fmu_path, n=300):
    with FMUFile(fmu_path) as fmu:
        s = Slave(fmu, "src")
        try:
            s.setup(0.0)
            s.enter_initialization()
            s.set({"coulomb_friction": 0.05, "noise_std": 0.1, "seed": 7})
            s.exit_initialization()
            t, out = 0.0, []
            for k in range(n):
                h = 0.002 + 0.003 * (k % 9)
                s.set({"V": 9.0 if k < n // 2 else -3.0})
                s.do_step(t, h)
                out.append(tuple(s.get(["omega", "omega_meas", "theta", "current", "counts"]).values()))
                t += h
            return out
        finally:
            s.free()


def test_fmpy_compiles_the_sources_into_a_binary_that_runs_the_same(native_fmus_dir, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("fmpy's source-FMU build needs CMake")
    unzipped = tmp_path / "DCMotor"
    with zipfile.ZipFile(native_fmus_dir / "DCMotor.fmu") as z:
        z.extractall(unzipped)
    ours = unzipped / "binaries" / "linux64" / "DCMotor.so"
    ours.unlink()                                     # only the sources are left for linux64
    (tmp_path / "cmake").mkdir()
    fmpy_build.build_platform_binary(unzipped, build_dir=tmp_path / "cmake")
    assert ours.is_file()                             # fmpy built it from sources/
    rebuilt = tmp_path / "DCMotor.fmu"
    with zipfile.ZipFile(rebuilt, "w") as z:
        for path in sorted(unzipped.rglob("*")):
            if path.is_file():
                z.write(path, path.relative_to(unzipped).as_posix())
    assert trajectory(rebuilt) == trajectory(native_fmus_dir / "DCMotor.fmu")
