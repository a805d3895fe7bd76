"""The native FMUs in hosts written in C, as third-party tools are: with an empty environment
(no Python anywhere in reach), and under valgrind for a long run and every bad call."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from emc_fmu.build import FMU_NAMES
from emc_fmu.fmi.interface import INPUT, INTERFACES, REAL
from emc_fmu.statusshim import SHIM_DIR

HOSTS = Path(__file__).parent / "hosts"


def compile_host(source: Path, out: Path) -> Path:
    subprocess.run(["gcc", "-O1", "-g", "-Wall", "-Wextra", "-Werror", f"-I{SHIM_DIR / 'include'}",
                    "-o", str(out), str(source), "-ldl", "-lm"], check=True, capture_output=True)
    return out


@pytest.fixture(scope="module")
def unzipped(native_fmus_dir, tmp_path_factory):
    """name -> (unzipped folder, guid) of each native FMU."""
    out = {}
    for name in FMU_NAMES:
        fmu = native_fmus_dir / f"{name}.fmu"
        d = tmp_path_factory.mktemp(f"native_{name}")
        with zipfile.ZipFile(fmu) as z:
            z.extractall(d)
        out[name] = (d, read_model_description(str(fmu)).guid)
    return out


@pytest.fixture(scope="module")
def abuse_host(tmp_path_factory):
    return compile_host(HOSTS / "abuse_host.c", tmp_path_factory.mktemp("abuse") / "abuse_host")


def real_inputs(name: str) -> str:
    return ",".join(str(vr) for vr, v in enumerate(INTERFACES[name])
                    if v.causality == INPUT and v.type == REAL)


@pytest.mark.parametrize("name", FMU_NAMES)
def test_every_bad_call_is_refused_with_an_empty_environment(abuse_host, unzipped, name):
    d, guid = unzipped[name]
    run = subprocess.run([str(abuse_host), str(d), name, guid, real_inputs(name), "2000"],
                         capture_output=True, text=True, timeout=120, env={})
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.strip().endswith("0 wrong, 28 messages"), run.stdout


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
@pytest.mark.parametrize("name", FMU_NAMES)
def test_valgrind_finds_nothing_in_the_bad_calls_and_a_long_run(abuse_host, unzipped, name):
    d, guid = unzipped[name]
    run = subprocess.run(["valgrind", "-q", "--error-exitcode=99", "--leak-check=full",
                          "--errors-for-leak-kinds=definite,indirect", str(abuse_host), str(d),
                          name, guid, real_inputs(name), "500"],
                         capture_output=True, text=True, timeout=600, env={})
    assert run.returncode == 0, run.stdout + run.stderr[-4000:]
    assert "0 wrong" in run.stdout and "ERROR SUMMARY" not in run.stderr


# ------------------------------------------------------------------ the loop of a C master
@pytest.fixture(scope="module")
def loop_host(tmp_path_factory):
    exe = tmp_path_factory.mktemp("loop") / "c_loop_host"
    subprocess.run(["gcc", "-O1", "-g", "-Wall", "-Wextra", "-Werror", f"-I{SHIM_DIR / 'include'}",
                    "-o", str(exe), str(HOSTS / "c_loop_host.c"), "-ldl", "-lpthread"],
                   check=True, capture_output=True)
    return exe


def run_loop(loop_host, unzipped, order, prefix=(), n_steps=None):
    from tests.test_c_host import LOOP_STEPS

    emc = [v.name for v in INTERFACES["EMCController"]]
    motor = [v.name for v in INTERFACES["DCMotor"]]
    (emc_dir, emc_guid), (motor_dir, motor_guid) = unzipped["EMCController"], unzipped["DCMotor"]
    args = [str(emc_dir), "EMCController", emc_guid, str(motor_dir), "DCMotor", motor_guid,
            *(str(emc.index(n)) for n in ("u", "y", "r")),
            *(str(motor.index(n)) for n in ("V", "omega_meas")), str(n_steps or LOOP_STEPS), order]
    return subprocess.run([*prefix, str(loop_host), *args], capture_output=True, text=True,
                          timeout=600, env={})


@pytest.mark.parametrize("order", ["controller-first", "plant-first"])
def test_a_c_master_runs_the_native_loop_with_no_python_at_all(loop_host, unzipped, order):
    """The EMCController -> DCMotor loop of tests/hosts/c_loop_host.c on the native FMUs, with an
    empty environment: the same trajectory as the plain models, and no libpython ever loaded."""
    from tests.test_c_host import LOOP_STEPS, _assert_same_trajectory, plain_loop

    run = run_loop(loop_host, unzipped, order)
    assert run.returncode == 0, (run.stdout[-1500:], run.stderr[-3000:])
    lines = run.stdout.splitlines()
    assert lines[-1] == "done"
    freed = ["EMCController", "DCMotor"] if order == "controller-first" else ["DCMotor", "EMCController"]
    for rnd, n in (("1", LOOP_STEPS), ("2", LOOP_STEPS // 4 + 1)):
        mine = [line.split()[1:] for line in lines if line.split()[0] == rnd]
        _assert_same_trajectory([tuple(map(float, f)) for f in mine[:n]], plain_loop(n))
        tail = [" ".join(f) for f in mine[n:]]
        assert tail == [f"freed {freed[0]}", f"freed {freed[1]}", "python -1", "mapped 0"], tail


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_valgrind_finds_nothing_in_the_native_loop(loop_host, unzipped):
    run = run_loop(loop_host, unzipped, "plant-first",
                   prefix=("valgrind", "-q", "--error-exitcode=99", "--leak-check=full",
                           "--errors-for-leak-kinds=definite,indirect"), n_steps=400)
    assert run.returncode == 0, run.stderr[-4000:]
    assert run.stdout.splitlines()[-1] == "done"
