"""The FMUs carry their own code: they run where the project is not installed, FMUs of
different builds coexist in one process, and pythonfmu's loader cannot wear them out."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from cosim.fmu import FMUFile, Slave
from emc_fmu import DCMotor, EMCController, MotorParams, PIController
from emc_fmu.build import PACKAGE_DIR, build_info, source_hash

DRIVER = textwrap.dedent('''
    """Drive an FMU with nothing but fmpy: print the trajectory as JSON."""
    import json, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    for name in ("emc_fmu", "cosim", "pythonfmu"):
        try:
            __import__(name)
        except ImportError:
            pass
        else:
            raise SystemExit(f"{name} is importable: not an isolated host")
    path, steps = sys.argv[1], json.loads(sys.argv[2])
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="iso")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    t, out = 0.0, []
    for h, inputs in steps:
        names = list(inputs)
        fmu.setReal([vr[n] for n in names], [inputs[n] for n in names])
        fmu.doStep(t, h)
        t += h
        out.append(fmu.getReal([vr[n] for n in sys.argv[3].split(",")]))
    print(json.dumps(out))
''')


@pytest.fixture(scope="module")
def fmpy_only_python(tmp_path_factory):
    """A fresh virtual environment with fmpy and nothing of this project."""
    env = tmp_path_factory.mktemp("fmpy_only_venv")
    subprocess.run([sys.executable, "-m", "venv", str(env)], check=True)
    python = env / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", "fmpy"], check=True,
                   capture_output=True)
    return python


def run_isolated(python, fmu, steps, outputs, tmp_path):
    host = tmp_path / "host"
    host.mkdir()
    shutil.copy(fmu, host / fmu.name)
    (host / "drive.py").write_text(DRIVER)
    run = subprocess.run([str(python), "drive.py", fmu.name, json.dumps(steps), ",".join(outputs)],
                         cwd=host, capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"})
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def test_motor_fmu_runs_in_a_python_with_only_fmpy(fmpy_only_python, fmus_dir, tmp_path):
    steps = [(0.01 + 0.001 * (k % 17), {"V": 8.0 * math.cos(0.05 * k)}) for k in range(200)]
    got = run_isolated(fmpy_only_python, fmus_dir / "DCMotor.fmu", steps, ["omega", "theta"], tmp_path)
    plain = DCMotor(MotorParams())
    for (h, inputs), (omega, theta) in zip(steps, got):
        plain.step(h, inputs["V"])
        assert (omega, theta) == pytest.approx((plain.omega, plain.theta), rel=1e-12, abs=1e-12)


def test_emc_fmu_runs_in_a_python_with_only_fmpy(fmpy_only_python, fmus_dir, tmp_path):
    steps = [(0.01 + 0.002 * (k % 11), {"y": 0.05 * k, "r": 6.0}) for k in range(100)]
    got = run_isolated(fmpy_only_python, fmus_dir / "EMCController.fmu", steps, ["u", "y_m"], tmp_path)
    plain, t = EMCController(), 0.0
    for (h, inputs), (u, y_m) in zip(steps, got):
        plain.update(t, inputs["y"], inputs["r"])
        assert (u, y_m) == pytest.approx((plain.u, plain.y_m), rel=1e-12, abs=1e-12)
        t += h


@pytest.fixture(scope="module")
def other_build(tmp_path_factory):
    """A PIController built from a modified copy of the sources: u_trk gets +1 V."""
    root = tmp_path_factory.mktemp("other_sources")
    shutil.copytree(PACKAGE_DIR, root / "emc_fmu", ignore=shutil.ignore_patterns("__pycache__"))
    pi = root / "emc_fmu" / "pi.py"
    text = pi.read_text()
    assert "self.u_trk = self.u_p + self.u_i" in text
    pi.write_text(text.replace("self.u_trk = self.u_p + self.u_i", "self.u_trk = self.u_p + self.u_i + 1.0"))
    out = root / "fmus"
    run = subprocess.run([sys.executable, "-m", "emc_fmu", "build", "--out", str(out), "--only",
                          "PIController"], cwd=root, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return out / "PIController.fmu"


def first_u_trk(path, name):
    fmu = FMUFile(path)
    s = Slave(fmu, name)
    try:
        s.setup(0.0)
        s.enter_initialization()
        s.exit_initialization()
        s.set({"y": 1.0, "r": 2.0})
        s.do_step(0.0, 0.02)
        return s.get(["u_trk"])["u_trk"]
    finally:
        s.free()
        fmu.close()


def test_fmus_of_different_builds_coexist_in_one_process(fmus_dir, other_build):
    assert build_info(other_build)["source_hash"] != source_hash()
    ours = first_u_trk(fmus_dir / "PIController.fmu", "ours")
    theirs = first_u_trk(other_build, "theirs")
    again = first_u_trk(fmus_dir / "PIController.fmu", "ours_again")
    plain = PIController()
    plain.update(0.0, 1.0, 2.0)
    assert ours == again == pytest.approx(plain.u_trk, rel=1e-15)
    assert theirs == pytest.approx(plain.u_trk + 1.0, rel=1e-15)
    assert [m for m in sys.modules if m == "emc_fmu" or m.startswith("emc_fmu.")]   # host's copy
    assert PIController().update(0.0, 1.0, 2.0) == plain.u                          # untouched


def test_many_instantiations_and_frees_do_not_wear_out_pythonfmus_loader(fmus_dir, tmp_path):
    """pythonfmu 0.7.0 drops a reference to the slave module's globals at each instantiation;
    the generated script takes one back (emc_fmu/build.py). Run in a subprocess: the failure
    mode is a crash of the host."""
    script = tmp_path / "stress.py"
    script.write_text(textwrap.dedent(f'''
        import gc
        from cosim.fmu import FMUFile, Slave
        for name in ("EMCController", "DCMotor"):
            for round in range(3):                      # re-extract: a new FMUFile each round
                fmu = FMUFile({str(fmus_dir)!r} + f"/{{name}}.fmu")
                for i in range(60):
                    s = Slave(fmu, f"{{name}}{{round}}_{{i}}")
                    s.setup(0.0); s.enter_initialization(); s.exit_initialization()
                    s.do_step(0.0, 0.01)
                    if i % 4 == 0:
                        s.reset()
                    s.free()
                    gc.collect()
                fmu.close()
        print("survived")
    '''))
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[1])
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip() == "survived"
