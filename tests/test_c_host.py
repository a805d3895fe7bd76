"""The FMUs in hosts written in C (tests/hosts/c_host.c, c_loop_host.c, c_thread_host.c), as in
a third-party FMI tool: no Python in the host process until the status shim loads libpython for
pythonfmu's binary (and starts Python, for every FMU, see the shim's "One interpreter for every
FMU")."""

from __future__ import annotations

import shutil
import subprocess
import sysconfig
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from emc_fmu import DCMotor, EMCController, EMCParams, MotorParams
from emc_fmu.fmi.interface import INTERFACES
from emc_fmu.statusshim import SHIM_DIR

HOST_SOURCE = Path(__file__).parent / "hosts" / "c_host.c"
LOOP_HOST_SOURCE = Path(__file__).parent / "hosts" / "c_loop_host.c"
THREAD_HOST_SOURCE = Path(__file__).parent / "hosts" / "c_thread_host.c"
N_STEPS = 60
LOOP_STEPS = 40


def _libpython() -> Path | None:
    libdir, soname = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME")
    path = Path(libdir or "") / (soname or "")
    return path if soname and path.is_file() else None


def _compile_host(source: Path, exe: Path, *libs: str) -> Path:
    subprocess.run(["gcc", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{SHIM_DIR / 'include'}",
                    "-o", str(exe), str(source), "-ldl", *libs], check=True, capture_output=True)
    return exe


def _host_env(env: dict) -> dict:
    """Nothing of this shell's environment but ``env`` and a PATH whose first python3 is this
    interpreter (embedded Python finds its standard library from it)."""
    return {"PATH": f"{sysconfig.get_config_var('BINDIR')}:/usr/bin:/bin", **env}


def _libpython_env(how: str) -> dict:
    lib = _libpython()
    if lib is None:
        pytest.skip("this Python has no shared libpython to offer a C host")
    return ({"EMC_FMU_LIBPYTHON": str(lib)} if how == "EMC_FMU_LIBPYTHON"
            else {"LD_LIBRARY_PATH": str(lib.parent)})


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    return _compile_host(HOST_SOURCE, tmp_path_factory.mktemp("c_host") / "c_host")


@pytest.fixture(scope="module")
def motor_dir(fmus_dir, tmp_path_factory):
    d = tmp_path_factory.mktemp("DCMotor_unzipped")
    with zipfile.ZipFile(fmus_dir / "DCMotor.fmu") as z:
        z.extractall(d)
    return d, read_model_description(str(fmus_dir / "DCMotor.fmu")).guid


def run_host(c_host, motor_dir, env):
    """Run the C host with nothing of this shell's environment but ``env`` (see _host_env)."""
    d, guid = motor_dir
    names = [v.name for v in INTERFACES["DCMotor"]]
    return subprocess.run([str(c_host), str(d), "DCMotor", guid, str(names.index("V")),
                           str(names.index("omega")), str(N_STEPS)],
                          capture_output=True, text=True, timeout=120, env=_host_env(env))


@pytest.mark.parametrize("how", ["EMC_FMU_LIBPYTHON", "dynamic linker search"])
def test_a_c_host_runs_the_motor_fmu_and_gets_fmi2Error_for_bad_calls(c_host, motor_dir, how):
    run = run_host(c_host, motor_dir, _libpython_env(how))
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[:2] == ["cycle 0 ok", "cycle 1 ok"]     # pythonfmu unloaded and loaded again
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


# ------------------------------------------------------------------ two FMUs in one C host
@pytest.fixture(scope="module")
def c_loop_host(tmp_path_factory):
    return _compile_host(LOOP_HOST_SOURCE, tmp_path_factory.mktemp("c_loop_host") / "c_loop_host")


@pytest.fixture(scope="module")
def loop_fmus(fmus_dir, tmp_path_factory):
    """EMCController and DCMotor unzipped: name -> (folder, guid)."""
    out = {}
    for name in ("EMCController", "DCMotor"):
        d = tmp_path_factory.mktemp(f"{name}_unzipped")
        with zipfile.ZipFile(fmus_dir / f"{name}.fmu") as z:
            z.extractall(d)
        out[name] = (d, read_model_description(str(fmus_dir / f"{name}.fmu")).guid)
    return out


def run_loop_host(c_loop_host, loop_fmus, order, env, prefix=(), n_steps=LOOP_STEPS):
    """The loop EMCController -> DCMotor in tests/hosts/c_loop_host.c, freeing in ``order``
    (run under the command ``prefix`` if given)."""
    emc = [v.name for v in INTERFACES["EMCController"]]
    motor = [v.name for v in INTERFACES["DCMotor"]]
    (emc_dir, emc_guid), (motor_dir, motor_guid) = loop_fmus["EMCController"], loop_fmus["DCMotor"]
    args = [str(emc_dir), "EMCController", emc_guid, str(motor_dir), "DCMotor", motor_guid,
            *(str(emc.index(n)) for n in ("u", "y", "r")),
            *(str(motor.index(n)) for n in ("V", "omega_meas")), str(n_steps), order]
    return subprocess.run([*prefix, str(c_loop_host), *args], capture_output=True, text=True,
                          timeout=600, env=_host_env(env))


def plain_loop(n_steps):
    """The same loop with the plain models: (t, u, omega_meas) after each step."""
    emc, motor = EMCController(EMCParams()), DCMotor(MotorParams())
    t, y, rows = 0.0, motor.omega_meas, []
    for k in range(n_steps):
        h = 0.005 * (1 + k % 4)
        u = emc.update(t, y, 6.0)
        motor.step(h, u)
        t += h
        y = motor.omega_meas
        rows.append((t, u, y))
    return rows


def _assert_same_trajectory(rows, expected):
    assert len(rows) == len(expected)
    for (t, u, y), (t0, u0, y0) in zip(rows, expected):
        assert t == pytest.approx(t0, abs=1e-15)
        assert u == pytest.approx(u0, rel=1e-12, abs=1e-12)
        assert y == pytest.approx(y0, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("how", ["EMC_FMU_LIBPYTHON", "dynamic linker search"])
@pytest.mark.parametrize("order", ["controller-first", "plant-first"])
def test_a_c_host_closes_the_loop_with_two_fmus_and_frees_them_in_either_order(
        c_loop_host, loop_fmus, order, how):
    """Regression: the FMU instantiated first started Python (pythonfmu's PyState) and finalised
    it with its last instance, under the other FMU's live instance: freeing the controller
    first crashed in the motor's next call (SIGSEGV in PyThreadState_New under
    PyGILState_Ensure); freeing the motor first crashed in round 2, where the motor is
    instantiated first. Round 2 also shows that the FMUs work again after everything was freed."""
    run = run_loop_host(c_loop_host, loop_fmus, order, _libpython_env(how))
    assert run.returncode == 0, (run.returncode, run.stdout[-1500:], run.stderr[-3000:])
    assert "Fatal Python error" not in run.stderr, run.stderr[-3000:]
    assert "[3 " not in run.stderr and "[4 " not in run.stderr, run.stderr[-3000:]  # no error log
    lines = run.stdout.splitlines()
    assert lines[-1] == "done"
    freed = ["EMCController", "DCMotor"] if order == "controller-first" else ["DCMotor", "EMCController"]
    for rnd, n_steps in (("1", LOOP_STEPS), ("2", LOOP_STEPS // 4 + 1)):
        mine = [line.split()[1:] for line in lines if line.split()[0] == rnd]
        rows = [tuple(map(float, f)) for f in mine[:n_steps]]
        _assert_same_trajectory(rows, plain_loop(n_steps))
        tail = [" ".join(f) for f in mine[n_steps:]]
        assert tail[:3] == [f"freed {freed[0]}", f"freed {freed[1]}", "python 1"], tail
        # pythonfmu's binaries are still unloaded with their FMU's last instance: at most the
        # first copy (never unloadable) stays mapped
        assert tail[3].startswith("mapped ") and 0 <= int(tail[3].split()[1]) <= 1, tail
    assert plain_loop(LOOP_STEPS)[-1][2] > 3.0            # the loop really moved the motor


def test_a_c_host_that_exits_with_live_instances_does_not_touch_freed_memory(
        c_loop_host, loop_fmus, tmp_path):
    """pythonfmu's exit path: its static std::shared_ptr<PyState> is destroyed by the exit
    handlers, then _dl_fini runs finalizePythonInterpreter on it again. With a PyState alive at
    exit (instances never freed, or sealed after fmi2Fatal) that read freed memory (2 invalid
    reads under valgrind with the earlier shim); the shim now drops the PyState after every
    fmi2Instantiate."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind is not installed")
    log = tmp_path / "valgrind.txt"
    env = {**_libpython_env("EMC_FMU_LIBPYTHON"), "PYTHONMALLOC": "malloc"}  # no pymalloc noise
    run = run_loop_host(c_loop_host, loop_fmus, "none", env, n_steps=4,
                        prefix=(valgrind, "--quiet", f"--log-file={log}"))
    assert run.returncode == 0, (run.stdout[-1500:], run.stderr[-3000:])
    assert run.stdout.splitlines()[-1] == "1 exit with live instances"
    text = log.read_text()
    bad = [line for line in text.splitlines()
           if any(w in line for w in ("Invalid read", "Invalid write", "Invalid free",
                                      "Mismatched free", "Process terminating"))]
    assert bad == [], text[-6000:]


@pytest.fixture(scope="module")
def c_thread_host(tmp_path_factory):
    return _compile_host(THREAD_HOST_SOURCE,
                         tmp_path_factory.mktemp("c_thread_host") / "c_thread_host", "-pthread")


def test_two_fmus_started_at_once_from_two_threads_start_one_python(c_thread_host, loop_fmus):
    """Each FMU's shim starts Python if it is not running, under a process-wide lock (their
    copies share no mutex). With pythonfmu deciding alone, 15 runs of 20 of this host crashed
    or failed (two Py_Initialize at once, or one FMU finalising Python under the other)."""
    (emc_dir, emc_guid), (motor_dir, motor_guid) = loop_fmus["EMCController"], loop_fmus["DCMotor"]
    env = _libpython_env("EMC_FMU_LIBPYTHON")
    for _ in range(5):      # a race: a few processes, each of which must be clean
        run = subprocess.run([str(c_thread_host), str(emc_dir), "EMCController", emc_guid,
                              str(motor_dir), "DCMotor", motor_guid], capture_output=True,
                             text=True, timeout=120, env=_host_env(env))
        assert (run.returncode, run.stdout.strip()) == (0, "1 1"), run.stderr[-3000:]
