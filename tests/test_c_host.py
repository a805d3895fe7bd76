"""The FMUs in a host written in C (tests/hosts/c_host.c), as in a third-party FMI tool: no
Python in the host process until the status shim loads libpython for pythonfmu's binary."""

from __future__ import annotations

import subprocess
import sysconfig
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from emc_fmu import DCMotor, MotorParams
from emc_fmu.fmi.interface import INTERFACES
from emc_fmu.statusshim import SHIM_DIR

HOST_SOURCE = Path(__file__).parent / "hosts" / "c_host.c"
N_STEPS = 60


def _libpython() -> Path | None:
    libdir, soname = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME")
    path = Path(libdir or "") / (soname or "")
    return path if soname and path.is_file() else None


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    exe = tmp_path_factory.mktemp("c_host") / "c_host"
    subprocess.run(["gcc", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{SHIM_DIR / 'include'}",
                    "-o", str(exe), str(HOST_SOURCE), "-ldl"], check=True, capture_output=True)
    return exe


@pytest.fixture(scope="module")
def motor_dir(fmus_dir, tmp_path_factory):
    d = tmp_path_factory.mktemp("DCMotor_unzipped")
    with zipfile.ZipFile(fmus_dir / "DCMotor.fmu") as z:
        z.extractall(d)
    return d, read_model_description(str(fmus_dir / "DCMotor.fmu")).guid


def run_host(c_host, motor_dir, env):
    """Run the C host with nothing of this shell's environment but ``env`` and a PATH whose
    first python3 is this interpreter (embedded Python finds its standard library from it)."""
    d, guid = motor_dir
    names = [v.name for v in INTERFACES["DCMotor"]]
    return subprocess.run([str(c_host), str(d), "DCMotor", guid, str(names.index("V")),
                           str(names.index("omega")), str(N_STEPS)],
                          capture_output=True, text=True, timeout=120,
                          env={"PATH": f"{sysconfig.get_config_var('BINDIR')}:/usr/bin:/bin", **env})


@pytest.mark.parametrize("how", ["EMC_FMU_LIBPYTHON", "dynamic linker search"])
def test_a_c_host_runs_the_motor_fmu_and_gets_fmi2Error_for_bad_calls(c_host, motor_dir, how):
    lib = _libpython()
    if lib is None:
        pytest.skip("this Python has no shared libpython to offer a C host")
    env = ({"EMC_FMU_LIBPYTHON": str(lib)} if how == "EMC_FMU_LIBPYTHON"
           else {"LD_LIBRARY_PATH": str(lib.parent)})
    run = run_host(c_host, motor_dir, env)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[:2] == ["cycle 0 ok", "cycle 1 ok"]     # Python released and started again
    lines = lines[2:]
    rows = [tuple(map(float, line.split())) for line in lines[:N_STEPS]]
    plain, t = DCMotor(MotorParams()), 0.0
    for k, (t_fmu, omega) in enumerate(rows):
        h = 0.005 * (1 + k % 4)
        plain.step(h, 6.0)
        t += h
        assert t_fmu == pytest.approx(t, abs=1e-15)
        assert omega == pytest.approx(plain.omega, rel=1e-12, abs=1e-12)
    assert lines[N_STEPS:] == ["bad-doStep 3", "bad-vr 3", "freed"]
    assert "expected currentCommunicationPoint" in run.stderr
    assert "vr[0] = 99999 is not a known variable of DCMotor" in run.stderr


def test_a_c_host_without_a_usable_libpython_gets_a_clear_message(c_host, motor_dir, tmp_path):
    run = run_host(c_host, motor_dir, {"EMC_FMU_LIBPYTHON": str(tmp_path / "no-libpython.so")})
    assert run.returncode == 2 and "fmi2Instantiate returned NULL" in run.stderr
    assert "it needs the Python 3 shared library, and loading" in run.stderr
    assert "no-libpython.so failed (set EMC_FMU_LIBPYTHON" in run.stderr
