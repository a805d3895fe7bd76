"""The native C cores of the DC motor, the robot and CPython's random generator
(emc_fmu/native/core/motor_core.c, robot_core.c, pyrandom.c) against the Python models
(emc_fmu/motor.py, emc_fmu/robot.py) and the `random` module, bit for bit.

tests/native/motor_driver.c is compiled once per module with the three cores; it reads one
command a line (hex floats in, hex floats out) and prints the whole state after each, or the
error message it builds from the core_problem as the Python models word it. Every float is
compared by its bits (float.hex, which also tells -0.0 from 0.0).
"""

from __future__ import annotations

import importlib.util
import math
import random
import re
import shutil
import subprocess
from pathlib import Path
from typing import NamedTuple

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from emc_fmu import constants as c
from emc_fmu.errors import InputError, ModelError, ParameterError, TimingError
from emc_fmu.motor import DCMotor, MotorParams
from emc_fmu.robot import DiffDriveRobot, RobotParams

ROOT = Path(__file__).resolve().parent.parent
CORE = ROOT / "emc_fmu" / "native" / "core"
CORE_SOURCES = [CORE / "pyrandom.c", CORE / "motor_core.c", CORE / "robot_core.c"]
DRIVER = ROOT / "tests" / "native" / "motor_driver.c"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]

INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1
INT64_MIN, INT64_MAX = -2 ** 63, 2 ** 63 - 1

# database=None: no .hypothesis/ directory written into the repository by these tests
PROPERTY = settings(max_examples=60, deadline=None, database=None)
QUICK = settings(max_examples=200, deadline=None, database=None)

MOTOR_KEYS = ("omega", "omega_meas", "theta", "current", "voltage", "time_s", "counts",
              "counts_last", "elapsed_s", "step_rad", "has_gauss_next", "gauss_next", "r_ohm",
              "a12", "a21", "a22", "sigma", "det", "delta2", "delta")
MOTOR_INT_KEYS = {"counts", "counts_last", "has_gauss_next"}
ROBOT_KEYS = ("x", "y", "theta", "time_s", "v", "yaw_rate")
PARAM_FIELDS = ("tau_m_s", "tau_a_s", "k_v", "inertia_kgm2", "supply_v", "coulomb_nm",
                "counts_per_rev", "noise_std_rad_s", "seed")


# ------------------------------------------------------------------ the driver

def compile_driver(out: Path, opt: str) -> Path:
    if shutil.which("gcc") is None:
        pytest.fail("gcc is not on PATH: the native core tests need it")
    exe = out / f"motor_driver{opt}"
    subprocess.run(["gcc", opt, "-std=c99", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror",
                    f"-I{CORE}", str(DRIVER), *map(str, CORE_SOURCES), "-lm", "-o", str(exe)],
                   check=True, capture_output=True, text=True)
    return exe


class Driver:
    """The driver program, kept running: one command in, one answer line out."""

    def __init__(self, exe: Path) -> None:
        self.proc = subprocess.Popen([str(exe)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, bufsize=1)

    def ask(self, *words) -> "Answer":
        line = " ".join(word(w) for w in words)
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        out = self.proc.stdout.readline()
        assert out, f"the driver died on {line!r} (exit status {self.proc.poll()})"
        return Answer(out)

    def close(self) -> None:
        self.proc.stdin.close()
        assert self.proc.wait(timeout=30) == 0


def word(w) -> str:
    if isinstance(w, float):
        return w.hex()
    if isinstance(w, bool):
        return str(int(w))
    return str(w)


def fx(text: str) -> float:
    return float.fromhex(text)


class Answer:
    """One answer: ok/err, the problem (code, name, values, message) and the states."""

    def __init__(self, line: str) -> None:
        self.line = line
        head, _, self.message = line.rstrip("\n").partition("\t")
        tokens = head.split()
        self.ok = tokens[0] == "ok"
        assert tokens[0] in ("ok", "err"), line
        if self.ok:
            rest = tokens[1:]
            self.code, self.name, self.values = 0, None, None
        else:
            self.code = int(tokens[1])
            self.name = None if tokens[2] == "-" else tokens[2]
            self.values = [fx(t) for t in tokens[3:7]]
            rest = tokens[7:]
        self.words = rest
        self.motors = []
        self.robot = None
        k = 0
        while k < len(rest):
            if rest[k] == "M":
                fields = rest[k + 1:k + 1 + len(MOTOR_KEYS)]
                self.motors.append({key: int(v) if key in MOTOR_INT_KEYS else fx(v)
                                    for key, v in zip(MOTOR_KEYS, fields)})
                k += 1 + len(MOTOR_KEYS)
            elif rest[k] == "R":
                self.robot = {key: fx(v) for key, v in zip(ROBOT_KEYS, rest[k + 1:k + 7])}
                k += 7
            else:
                k += 1


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    d = Driver(compile_driver(tmp_path_factory.mktemp("motor_driver"), "-O2"))
    yield d
    d.close()


# ------------------------------------------------------------------ the Python side

def motor_state(m: DCMotor) -> dict:
    f, e = m._flow, m.encoder
    g = e.rng.gauss_next
    return {"omega": m.omega, "omega_meas": m.omega_meas, "theta": m.theta,
            "current": m.current, "voltage": m.voltage, "time_s": m.time_s,
            "counts": m.counts, "counts_last": e.counts_last, "elapsed_s": e.elapsed_s,
            "step_rad": e.step_rad, "has_gauss_next": int(g is not None),
            "gauss_next": 0.0 if g is None else g, "r_ohm": f.r, "a12": f.a12, "a21": f.a21,
            "a22": f.a22, "sigma": f.sigma, "det": f.det, "delta2": f.delta2,
            "delta": f.delta}


def robot_state(b: DiffDriveRobot) -> dict:
    return {"x": b.x, "y": b.y, "theta": b.theta, "time_s": b.time_s, "v": b.v,
            "yaw_rate": b.yaw_rate}


def show(x) -> str:
    return x.hex() if isinstance(x, float) else repr(x)


def same(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return isinstance(a, float) and isinstance(b, float) and a.hex() == b.hex()
    return a == b


def differences(got: dict, want: dict, context) -> list[str]:
    """The values whose bits differ, as one message headed by the context (a string, or a
    function giving one, built only when something differs); [] when all are the same."""
    bad = [f"  {key}: C {show(got[key])} != Python {show(want[key])}"
           for key in want if not same(got[key], want[key])]
    if not bad:
        return []
    text = context() if callable(context) else context
    return [text + "\n" + "\n".join(bad)]


def motor_differences(answer: Answer, m: DCMotor, context, index: int = 0) -> list[str]:
    if len(answer.motors) <= index:
        return [f"no motor state {index} in the answer: {answer.line!r}"]
    return differences(answer.motors[index], motor_state(m), context)


def robot_differences(answer: Answer, b: DiffDriveRobot, context) -> list[str]:
    if answer.robot is None or len(answer.motors) < 2:
        return [f"no robot state in the answer: {answer.line!r}"]
    text = context if callable(context) else (lambda: context)
    return (differences(answer.robot, robot_state(b), text)
            or differences(answer.motors[0], motor_state(b.left), lambda: text() + " (left motor)")
            or differences(answer.motors[1], motor_state(b.right),
                           lambda: text() + " (right motor)"))


def assert_motor(answer: Answer, m: DCMotor, context, index: int = 0) -> None:
    bad = motor_differences(answer, m, context, index)
    assert not bad, bad[0]


def assert_robot(answer: Answer, b: DiffDriveRobot, context) -> None:
    bad = robot_differences(answer, b, context)
    assert not bad, bad[0]


class Run(NamedTuple):
    """A sequence played on the Python model and the C core: the model at the end and what
    differed (the first difference only, the run stops there; [] when the two agree)."""
    model: object
    problems: list[str]


def motor_words(p: MotorParams) -> list:
    return [float(p.tau_m_s), float(p.tau_a_s), float(p.k_v), float(p.inertia_kgm2),
            float(p.supply_v), float(p.coulomb_nm), int(p.counts_per_rev),
            float(p.noise_std_rad_s), int(p.seed)]


def raw_motor_words(values: dict) -> list:
    """The driver's words for parameter values that MotorParams may refuse."""
    return [float(values[f]) if f not in ("counts_per_rev", "seed") else int(values[f])
            for f in PARAM_FIELDS]


def robot_words(p: RobotParams, x0=0.0, y0=0.0, theta0=0.0) -> list:
    return [float(p.wheel_radius_m), float(p.track_m), float(p.substep_s), *motor_words(p.left),
            *motor_words(p.right), float(x0), float(y0), float(theta0)]


# ------------------------------------------------------------------ strategies

def log_uniform(lo: float, hi: float):
    return st.floats(math.log(lo), math.log(hi)).map(math.exp)


def finite(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


@st.composite
def motor_params(draw, friction: bool | None = None, noise: bool | None = None):
    """Over-, critically and under-damped motors (tau_m < 4 tau_a), with or without friction
    and noise."""
    tau_m = draw(st.just(c.TAU_M_S) | log_uniform(1e-3, 0.2))
    tau_a = draw(st.just(c.TAU_A_S) | st.just(tau_m / 4.0) | log_uniform(1e-4, 0.05))
    with_friction = draw(st.booleans()) if friction is None else friction
    with_noise = draw(st.booleans()) if noise is None else noise
    return MotorParams(
        tau_m_s=tau_m, tau_a_s=tau_a,
        k_v=draw(st.just(c.K_V) | log_uniform(0.1, 3.0)),
        inertia_kgm2=draw(st.just(c.INERTIA_KGM2) | log_uniform(1e-4, 0.1)),
        supply_v=draw(st.just(12.0) | finite(1.0, 24.0)),
        coulomb_nm=draw(log_uniform(1e-3, 0.5)) if with_friction else 0.0,
        counts_per_rev=draw(st.just(720) | st.integers(1, 10000)),
        noise_std_rad_s=draw(log_uniform(1e-3, 2.0)) if with_noise else 0.0,
        seed=draw(st.integers(INT32_MIN, INT32_MAX)))


INTERVALS = st.sampled_from([1e-6, 1e-5, 1e-3, 0.01, 0.1, 1.0, 10.0]) | log_uniform(1e-6, 10.0)
VOLTAGES = (finite(-30.0, 30.0) | finite(-2.0, 2.0)
            | st.sampled_from([0.0, -0.0, 0.3, -0.3, 12.0, -12.0, 100.0, -1e6]))
LOADS = st.just(0.0) | finite(-0.5, 0.5) | st.sampled_from([0.1, -0.1])
MOTOR_OPS = st.lists(st.tuples(st.just("step"), INTERVALS, VOLTAGES, LOADS, st.booleans())
                     | st.just(("reset",)), min_size=1, max_size=25)


def run_motor(driver, p: MotorParams, ops, omega0=0.0, theta0=0.0) -> Run:
    m = DCMotor(p, omega0=omega0, theta0=theta0)
    answer = driver.ask("motor", *motor_words(p), float(omega0), float(theta0))
    if not answer.ok:
        return Run(m, [f"init {p} refused: {answer.line!r}"])
    problems = motor_differences(answer, m, f"after init {p}")
    for k, op in enumerate(ops):
        if problems:
            break
        if op[0] == "reset":
            m.reset()
            answer = driver.ask("mreset")
        else:
            _, h, v, load, sample = op
            try:
                m.step(h, v, load, sample=sample)
                error = None
            except ModelError as exc:
                error = str(exc)
            answer = driver.ask("mstep", float(h), float(v), float(load), sample)
            if answer.message != (error or ""):
                return Run(m, [f"op {k} {op}: C {answer.line!r}, Python {error!r}"])
        problems = motor_differences(answer, m, lambda: f"op {k} {op} of {ops} with {p}")
    return Run(m, problems)


# ------------------------------------------------------------------ motor: bit for bit

@PROPERTY
@given(p=motor_params(), ops=MOTOR_OPS, omega0=st.just(0.0) | finite(-20.0, 20.0),
       theta0=st.just(0.0) | finite(-1e3, 1e3) | st.sampled_from([1e12, -3.5e13]))
def test_motor_sequences_are_bit_exact(driver, p, ops, omega0, theta0):
    assert not run_motor(driver, p, ops, omega0, theta0).problems


@PROPERTY
@given(p=motor_params(friction=True),
       ops=st.lists(st.tuples(st.just("step"), INTERVALS,
                              finite(-1.5, 1.5) | st.sampled_from([0.0, 0.5, -0.5]),
                              LOADS, st.booleans()), min_size=5, max_size=30),
       omega0=st.just(0.0) | finite(-5.0, 5.0))
def test_motor_stick_slip_is_bit_exact(driver, p, ops, omega0):
    """Coulomb friction with small voltages that change sign: stiction, break-away, zero
    crossings (also oscillating ones of the under-damped motors)."""
    assert not run_motor(driver, p, ops, omega0).problems


@PROPERTY
@given(p=motor_params(noise=True),
       ops=st.lists(st.tuples(st.just("step"), st.sampled_from([1e-3, 0.01, 0.013, 0.05])
                              | INTERVALS, VOLTAGES, LOADS, st.booleans())
                    | st.just(("reset",)), min_size=5, max_size=40))
def test_motor_encoder_noise_is_bit_exact(driver, p, ops):
    """The noisy measured speed draws what random.Random(seed).gauss draws (gauss_next kept
    between samples, fresh generator after reset)."""
    assert not run_motor(driver, p, ops).problems


def test_motor_paper_values_long_run(driver):
    """A long deterministic run of the default motor: 2000 samples at 10 ms with a jittered
    sampling interval, voltage steps beyond the supply, friction, load and noise."""
    rng = random.Random(20240611)
    for p in (MotorParams(), MotorParams(coulomb_nm=0.3, noise_std_rad_s=0.2, seed=-7)):
        ops = []
        for k in range(2000):
            v = (15.0, -6.0, 0.4, -0.4, 3.0)[(k // 200) % 5] + rng.uniform(-0.5, 0.5)
            ops.append(("step", 0.01 * rng.uniform(0.5, 1.5), v, (k // 300 % 3 - 1) * 0.1,
                        k % 3 != 0))
        ops += [("step", 10.0, 1.0, 0.0, True), ("step", 1e-6, -20.0, 0.0, True)]
        m, problems = run_motor(driver, p, ops)
        assert not problems
        assert m.time_s > 20.0            # the run really happened (not stopped early)


def test_default_parameters_match(driver):
    answer = driver.ask("mdefaults")
    p = MotorParams()
    got = answer.words
    want = [*motor_words(p), p.resistance_ohm, p.inductance_h]
    assert [fx(w) if isinstance(v, float) else int(w) for w, v in zip(got, want)] == want
    assert fx(got[-2]).hex() == p.resistance_ohm.hex()
    assert fx(got[-1]).hex() == p.inductance_h.hex()
    robot = driver.ask("rdefaults").words
    rp = RobotParams()
    want = [rp.wheel_radius_m, rp.track_m, rp.substep_s, *motor_words(rp.left),
            *motor_words(rp.right)]
    assert [fx(w) if isinstance(v, float) else int(w) for w, v in zip(robot, want)] == want
    assert len(robot) == len(want)


# ------------------------------------------------------------------ motor: errors

BAD_POSITIVE = [math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, -5e-324]
BAD_NON_NEGATIVE = [math.nan, math.inf, -math.inf, -1.0, -5e-324]
POSITIVE_FIELDS = ("tau_m_s", "tau_a_s", "k_v", "inertia_kgm2", "supply_v")
NON_NEGATIVE_FIELDS = ("coulomb_nm", "noise_std_rad_s")
CODE_OF = {"expected a finite number": 1, "expected a finite value > 0": 2,
           "expected a finite value >= 0": 3, "expected an integer >= 1": 5}


def python_error(build):
    try:
        build()
    except ModelError as exc:
        return exc
    return None


def code_of(message: str) -> int:
    return next(code for text, code in CODE_OF.items() if message.endswith(text))


def bad_param_cases():
    for f in POSITIVE_FIELDS:
        for v in BAD_POSITIVE:
            yield f, v
    for f in NON_NEGATIVE_FIELDS:
        for v in BAD_NON_NEGATIVE:
            yield f, v
    for v in (0, -1, INT32_MIN):
        yield "counts_per_rev", v


@pytest.mark.parametrize("field,value", list(bad_param_cases()))
def test_motor_parameter_errors(driver, field, value):
    values = {f: getattr(MotorParams(), f) for f in PARAM_FIELDS}
    values[field] = value
    exc = python_error(lambda: MotorParams(**values))
    assert isinstance(exc, ParameterError)
    answer = driver.ask("motor", *raw_motor_words(values), 0.0, 0.0)
    assert not answer.ok
    assert answer.message == str(exc)
    assert answer.code == code_of(str(exc))
    assert answer.name == str(exc).split(" = ")[0]
    assert same(answer.values[0], float(value))


PARAM_VALUES = {
    "tau_m_s": st.sampled_from([c.TAU_M_S, 0.01]) | st.sampled_from(BAD_POSITIVE),
    "tau_a_s": st.sampled_from([c.TAU_A_S, 0.004]) | st.sampled_from(BAD_POSITIVE),
    "k_v": st.sampled_from([c.K_V, 0.5]) | st.sampled_from(BAD_POSITIVE),
    "inertia_kgm2": st.sampled_from([0.01, 0.002]) | st.sampled_from(BAD_POSITIVE),
    "supply_v": st.sampled_from([12.0, 5.0]) | st.sampled_from(BAD_POSITIVE),
    "coulomb_nm": st.sampled_from([0.0, 0.2]) | st.sampled_from(BAD_NON_NEGATIVE),
    "counts_per_rev": st.sampled_from([720, 1]) | st.integers(INT32_MIN, 0),
    "noise_std_rad_s": st.sampled_from([0.0, 0.1]) | st.sampled_from(BAD_NON_NEGATIVE),
    "seed": st.integers(INT32_MIN, INT32_MAX),
}


@QUICK
@given(values=st.fixed_dictionaries(PARAM_VALUES),
       omega0=st.sampled_from([0.0, 1.5, math.nan, math.inf, -math.inf]),
       theta0=st.sampled_from([0.0, -2.0, math.nan, -math.inf]))
def test_motor_first_bad_parameter_is_reported(driver, values, omega0, theta0):
    """Several bad values at once: the first in the order of MotorParams (then omega0,
    theta0) is the one reported, with Python's message."""
    exc = python_error(lambda: DCMotor(MotorParams(**values), omega0=omega0, theta0=theta0))
    answer = driver.ask("motor", *raw_motor_words(values), float(omega0), float(theta0))
    if exc is None:
        assert answer.ok, answer.line
        assert_motor(answer, DCMotor(MotorParams(**values), omega0, theta0), "init")
    else:
        assert isinstance(exc, ParameterError)
        assert not answer.ok and answer.message == str(exc)
        assert answer.code == code_of(str(exc))


RUN_TIME_BAD = [("h", x) for x in (math.nan, math.inf, -math.inf, 0.0, -0.0, -1e-9)] + \
               [("V", x) for x in (math.nan, math.inf, -math.inf)] + \
               [("load", x) for x in (math.nan, math.inf, -math.inf)]


@pytest.mark.parametrize("which,value", RUN_TIME_BAD)
@pytest.mark.parametrize("friction", [0.0, 0.2])
def test_motor_step_errors_change_nothing(driver, which, value, friction):
    p = MotorParams(coulomb_nm=friction, noise_std_rad_s=0.1, seed=3)
    m = DCMotor(p)
    assert driver.ask("motor", *motor_words(p), 0.0, 0.0).ok
    m.step(0.013, 5.0, 0.05)
    assert driver.ask("mstep", 0.013, 5.0, 0.05, 1).ok
    args = {"h": 0.01, "V": 4.0, "load": 0.0}
    args[which] = value
    with pytest.raises(ModelError) as info:
        m.step(args["h"], args["V"], args["load"], sample=True)
    assert isinstance(info.value, TimingError if which == "h" else InputError)
    answer = driver.ask("mstep", args["h"], args["V"], args["load"], 1)
    assert not answer.ok
    assert answer.message == str(info.value)
    assert answer.code == code_of(str(info.value))
    assert answer.name == {"h": "h", "V": "V", "load": "load_torque"}[which]
    assert_motor(answer, m, "after a refused step")
    m.step(0.02, -3.0, 0.0)                       # and both carry on alike
    assert_motor(driver.ask("mstep", 0.02, -3.0, 0.0, 1), m, "after the refused step")


def test_motor_many_oscillating_friction_events_are_bit_exact(driver):
    """A lightly damped motor (tau_m tau_a = 1e-9 s^2: 31.6 krad/s, decaying at 0.5 1/s) with a
    tiny friction torque crosses zero speed ~3000 times in one step of 0.3 s: thousands of
    events, each located among thousands of speed extrema."""
    p = MotorParams(tau_m_s=1e-9, tau_a_s=1.0, coulomb_nm=1e-9)
    m = DCMotor(p, omega0=5.0)
    calls = []
    first_zero = m._first_zero
    m._first_zero = lambda *a: calls.append(a) or first_zero(*a)
    assert driver.ask("motor", *motor_words(p), 5.0, 0.0).ok
    m.step(0.3, 0.0, 0.0)
    assert len(calls) > 2500                    # the events really happened
    assert_motor(driver.ask("mstep", 0.3, 0.0, 0.0, 1), m, "after ~3000 events")
    m.step(0.01, 1.0, 0.0)
    assert_motor(driver.ask("mstep", 0.01, 1.0, 0.0, 1), m, "after the next step")


def test_motor_root_cap_is_the_same(driver):
    """More than 100000 speed extrema in one step (an oscillation about 3.6 rad/s that never
    reaches zero): the Python list stops at 100000 roots; the C generator at the same one."""
    p = MotorParams(tau_m_s=1e-9, tau_a_s=1.0, coulomb_nm=1e-9)
    m = DCMotor(p, omega0=4.0)
    lengths = []
    extrema = m._flow.speed_extrema
    m._flow.speed_extrema = lambda *a: (lambda r: lengths.append(len(r)) or r)(extrema(*a))
    assert driver.ask("motor", *motor_words(p), 4.0, 0.0).ok
    m.step(12.0, 5.0, 0.0)
    assert lengths == [100000]
    assert_motor(driver.ask("mstep", 12.0, 5.0, 0.0, 1), m, "after 100000 extrema")


def test_squares_are_libm_pow(driver):
    """Python's k_v ** 2 is libm's pow(k_v, 2.0), which differs from k_v * k_v in the last bit
    for about one argument in a thousand; a compiler folding pow(x, 2.0) into x * x would
    give another resistance. Here k_v values for which the two differ."""
    rng = random.Random(1)
    found = []
    while len(found) < 12:
        x = rng.uniform(0.1, 4.0)
        if x ** 2 != x * x:
            found.append(x)
    for k_v in found:
        p = MotorParams(k_v=k_v)
        m = DCMotor(p)
        answer = driver.ask("motor", *motor_words(p), 0.0, 0.0)
        assert answer.motors[0]["r_ohm"].hex() == p.resistance_ohm.hex(), k_v.hex()
        m.step(0.01, 6.0, 0.0)
        assert_motor(driver.ask("mstep", 0.01, 6.0, 0.0, 1), m, f"k_v = {k_v.hex()}")


# Break-away from stiction with a load close to the friction torque: once the current has built
# up, the net torque equals the friction torque to the last bit, so the slip starts with a zero
# acceleration; the Python model then alternates a stiction phase of -0.0 s and a slip of ~1e-80
# s without advancing and raises after MAX_SEGMENTS events (a quirk of emc_fmu/motor.py that
# the C core reproduces, as it must give the same numbers).
CHATTER = MotorParams(tau_m_s=math.exp(-5.0), tau_a_s=0.0016844867497713668,
                      coulomb_nm=math.exp(-0.78125))
CHATTER_STEP = (1e-6, -12.0, 0.453125)


def test_motor_too_many_friction_events(driver):
    """Python raises after advancing through the 10000 events it resolved, the time not
    advanced; the C core says the same and stops at the same state."""
    m = DCMotor(CHATTER)
    assert driver.ask("motor", *motor_words(CHATTER), 0.0, 0.0).ok
    m.step(2e-3, 1.0, 0.0)
    assert_motor(driver.ask("mstep", 2e-3, 1.0, 0.0, 1), m, "before")
    m.step(2e-3, 0.0, 0.0)
    m.step(0.5, -12.0, 0.0)
    m.step(0.5, 0.0, 0.453125)
    driver.ask("mstep", 2e-3, 0.0, 0.0, 1)
    driver.ask("mstep", 0.5, -12.0, 0.0, 1)
    assert_motor(driver.ask("mstep", 0.5, 0.0, 0.453125, 1), m, "at rest")
    m.reset()
    assert_motor(driver.ask("mreset"), m, "after reset")
    with pytest.raises(ModelError) as info:
        m.step(*CHATTER_STEP)
    assert "stick/slip events" in str(info.value)
    answer = driver.ask("mstep", *CHATTER_STEP, 1)
    assert not answer.ok
    assert answer.code == 8 and answer.name is None
    assert answer.values[:3] == [10000.0, CHATTER_STEP[0], m.time_s]
    assert answer.message == str(info.value)
    assert_motor(answer, m, "after too many events")


# ------------------------------------------------------------------ robot

@st.composite
def robot_params(draw):
    return RobotParams(wheel_radius_m=draw(st.just(c.WHEEL_RADIUS_M) | log_uniform(0.01, 0.1)),
                       track_m=draw(st.just(c.TRACK_M) | log_uniform(0.05, 0.5)),
                       left=draw(motor_params()), right=draw(motor_params()),
                       substep_s=draw(st.just(0.001) | log_uniform(1e-3, 0.02)))


ROBOT_INTERVALS = st.sampled_from([1e-6, 1e-3, 0.01, 0.025, 0.1, 1.0]) | log_uniform(1e-6, 1.0)
ROBOT_OPS = st.lists(st.tuples(st.just("step"), ROBOT_INTERVALS, VOLTAGES, VOLTAGES, LOADS,
                               LOADS, st.booleans()) | st.just(("reset",)),
                     min_size=1, max_size=10)


def run_robot(driver, p: RobotParams, ops, x0=0.0, y0=0.0, theta0=0.0) -> Run:
    b = DiffDriveRobot(p, x0=x0, y0=y0, theta0=theta0)
    answer = driver.ask("robot", *robot_words(p, x0, y0, theta0))
    if not answer.ok:
        return Run(b, [f"init {p} refused: {answer.line!r}"])
    problems = robot_differences(answer, b, "after init")
    for k, op in enumerate(ops):
        if problems:
            break
        if op[0] == "reset":
            b.reset()
            answer = driver.ask("rreset")
        else:
            _, h, vl, vr, ll, lr, sample = op
            try:
                b.step(h, vl, vr, ll, lr, sample=sample)
                error = None
            except ModelError as exc:
                error = str(exc)
            answer = driver.ask("rstep", float(h), float(vl), float(vr), float(ll), float(lr),
                                sample)
            if answer.message != (error or ""):
                return Run(b, [f"op {k} {op}: C {answer.line!r}, Python {error!r}"])
        problems = robot_differences(answer, b, lambda: f"op {k} {op} of {ops} with {p}")
    return Run(b, problems)


@settings(max_examples=40, deadline=None, database=None)
@given(p=robot_params(), ops=ROBOT_OPS, x0=st.just(0.0) | finite(-10.0, 10.0),
       y0=st.just(0.0) | finite(-10.0, 10.0), theta0=st.just(0.0) | finite(-7.0, 7.0))
def test_robot_sequences_are_bit_exact(driver, p, ops, x0, y0, theta0):
    assert not run_robot(driver, p, ops, x0, y0, theta0).problems


def test_robot_long_run(driver):
    """The default robot driving curves for 20 s at 25 ms with jitter and a 10 s step, then the
    same with friction, noise and a coarse sub-step."""
    rng = random.Random(7)
    noisy = MotorParams(coulomb_nm=0.1, noise_std_rad_s=0.3, seed=INT32_MIN)
    for p in (RobotParams(), RobotParams(left=noisy, right=MotorParams(seed=INT32_MAX),
                                         substep_s=0.004)):
        ops = [("step", 0.025 * rng.uniform(0.6, 1.4), rng.uniform(-14.0, 14.0),
                rng.uniform(-14.0, 14.0), rng.choice([0.0, 0.05, -0.05]), 0.0, k % 4 != 1)
               for k in range(800)]
        ops += [("step", 10.0, 3.0, 5.0, 0.0, 0.0, True), ("reset",),
                ("step", 0.5, 6.0, -6.0, 0.0, 0.0, True)]
        b, problems = run_robot(driver, p, ops, 1.0, -2.0, 0.5)
        assert not problems
        assert b.time_s == 0.5 and b.theta != 0.5      # the run ended as scheduled


@pytest.mark.parametrize("side", ["left", "right"])
def test_robot_too_many_friction_events(driver, side):
    """One motor fails in a sub-step: the pose has advanced by the sub-steps before, the robot's
    time not (and when the left one fails, the right one has not stepped this sub-step); the
    same problem comes out of the robot."""
    other = MotorParams(noise_std_rad_s=0.1)
    left, right = (CHATTER, other) if side == "left" else (other, CHATTER)
    p = RobotParams(left=left, right=right, substep_s=2e-7)
    h, v_stuck, load = CHATTER_STEP
    volts = (v_stuck, 6.0) if side == "left" else (6.0, v_stuck)
    loads = (load, 0.0) if side == "left" else (0.0, load)
    b = DiffDriveRobot(p)
    assert driver.ask("robot", *robot_words(p)).ok
    b.step(0.01, 5.0, 0.0)
    b.reset()
    with pytest.raises(ModelError) as info:
        b.step(h, *volts, *loads)
    driver.ask("rstep", 0.01, 5.0, 0.0, 0.0, 0.0, 1)
    assert driver.ask("rreset").ok
    answer = driver.ask("rstep", h, *volts, *loads, 1)
    assert not answer.ok and answer.code == 8
    assert answer.message == str(info.value)
    assert b.left.time_s > 0.0 and b.time_s == 0.0
    assert_robot(answer, b, "after too many events in a sub-step")


SIDE_FIELD_NAMES = {"tau_m_s": "tau_m", "tau_a_s": "tau_a", "k_v": "k_v",
                    "inertia_kgm2": "inertia", "supply_v": "supply_v",
                    "coulomb_nm": "coulomb_friction", "noise_std_rad_s": "noise_std",
                    "counts_per_rev": "counts_per_rev"}


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("field,value", [(f, v) for f, v in bad_param_cases()
                                         if v in (math.nan, -0.0, -1.0, 0, INT32_MIN)
                                         or math.isinf(v) and v > 0])
def test_robot_motor_parameter_errors_are_prefixed(driver, side, field, value):
    """A bad motor parameter: Python's MotorParams message with the side's prefix
    ("left.tau_m = ..."), as the FMU names its parameters."""
    values = {f: getattr(MotorParams(), f) for f in PARAM_FIELDS}
    values[field] = value
    exc = python_error(lambda: MotorParams(**values))
    assert isinstance(exc, ParameterError)
    good = motor_words(MotorParams(seed=9))
    bad = raw_motor_words(values)
    left, right = (bad, good) if side == "left" else (good, bad)
    answer = driver.ask("robot", 0.033, 0.16, 0.001, *left, *right, 0.0, 0.0, 0.0)
    assert not answer.ok
    assert answer.message == f"{side}.{exc}"
    assert answer.name == f"{side}.{SIDE_FIELD_NAMES[field]}"
    assert answer.code == code_of(str(exc))


@pytest.mark.parametrize("geometry", [(0.0, 0.16, 0.001), (0.033, -1.0, 0.001),
                                      (0.033, 0.16, math.nan), (math.inf, math.nan, 0.0),
                                      (0.033, 0.0, -0.0)])
def test_robot_geometry_errors(driver, geometry):
    r, track, substep = geometry
    exc = python_error(lambda: RobotParams(wheel_radius_m=r, track_m=track, substep_s=substep))
    assert isinstance(exc, ParameterError)
    p = RobotParams()
    answer = driver.ask("robot", r, track, substep, *motor_words(p.left), *motor_words(p.right),
                        0.0, 0.0, 0.0)
    assert not answer.ok and answer.message == str(exc)
    assert answer.code == code_of(str(exc))


def test_robot_parameter_order(driver):
    """Both motors bad and the geometry bad: the left motor is reported, then the right one,
    then the geometry; then the initial pose."""
    bad_left = raw_motor_words({**{f: getattr(MotorParams(), f) for f in PARAM_FIELDS},
                                "noise_std_rad_s": -1.0})
    bad_right = raw_motor_words({**{f: getattr(MotorParams(), f) for f in PARAM_FIELDS},
                                 "tau_m_s": 0.0})
    good = motor_words(MotorParams())
    cases = [((0.0, 0.16, 0.0), bad_left, bad_right, (0.0, 0.0, 0.0),
              "left.noise_std = -1.0: expected a finite value >= 0"),
             ((0.0, 0.16, 0.0), good, bad_right, (0.0, 0.0, 0.0),
              "right.tau_m = 0.0: expected a finite value > 0"),
             ((0.033, 0.0, 0.0), good, good, (math.nan, 0.0, 0.0), None),
             ((0.033, 0.16, 0.001), good, good, (0.0, math.inf, math.nan), None),
             ((0.033, 0.16, 0.001), good, good, (0.0, 1.0, -math.inf), None)]
    for (r, track, substep), left, right, (x0, y0, th0), want in cases:
        if want is None:
            exc = python_error(lambda: DiffDriveRobot(
                RobotParams(wheel_radius_m=r, track_m=track, substep_s=substep),
                x0=x0, y0=y0, theta0=th0))
            assert isinstance(exc, ParameterError)
            want = str(exc)
        answer = driver.ask("robot", r, track, substep, *left, *right, x0, y0, th0)
        assert not answer.ok and answer.message == want


ROBOT_RUN_TIME_BAD = [(0, x) for x in (math.nan, 0.0, -0.0, -2.0, math.inf)] + \
                     [(k, x) for k in (1, 2, 3, 4) for x in (math.nan, math.inf, -math.inf)]


@pytest.mark.parametrize("index,value", ROBOT_RUN_TIME_BAD)
def test_robot_step_errors_change_nothing(driver, index, value):
    p = RobotParams(left=MotorParams(noise_std_rad_s=0.1, seed=5))
    b = DiffDriveRobot(p)
    assert driver.ask("robot", *robot_words(p)).ok
    b.step(0.02, 4.0, 7.0)
    assert driver.ask("rstep", 0.02, 4.0, 7.0, 0.0, 0.0, 1).ok
    args = [0.01, 3.0, 3.0, 0.0, 0.0]
    args[index] = value
    if index != 4:
        args[4] = math.nan            # a later bad input: the first one is the one reported
    with pytest.raises(ModelError) as info:
        b.step(*args)
    assert isinstance(info.value, TimingError if index == 0 else InputError)
    answer = driver.ask("rstep", *args, 1)
    assert not answer.ok and answer.message == str(info.value)
    assert answer.name == ("h", "V_left", "V_right", "load_left", "load_right")[index]
    assert_robot(answer, b, "after a refused step")


# ------------------------------------------------------------------ pyrandom

SEEDS = [0, 1, -1, 2, -2, 42, 12345, INT32_MAX, INT32_MIN, 2 ** 32 - 1, 2 ** 32, -(2 ** 32),
         2 ** 32 + 1, 2 ** 53 + 7, INT64_MAX, INT64_MIN, INT64_MIN + 1]


def assert_generator_state(driver, r: random.Random, context: str) -> None:
    answer = driver.ask("state")
    index, has_gauss, gauss_next, *mt = answer.words
    version, internal, g = r.getstate()
    assert int(index) == internal[-1], context
    assert [int(w) for w in mt] == list(internal[:-1]), context
    assert int(has_gauss) == (g is not None), context
    if g is not None:
        assert fx(gauss_next).hex() == g.hex(), context


@pytest.mark.parametrize("seed", SEEDS)
def test_seeded_generator_state_and_sequences(driver, seed):
    """The whole MT19937 state after seeding, then 1500 random() (5 regenerations of the 624
    words) and 700 gauss() values, then the state again."""
    r = random.Random(seed)
    assert driver.ask("seed", seed).ok
    assert_generator_state(driver, r, f"seed {seed}")
    for k in range(1500):
        got = fx(driver.ask("random").words[0])
        want = r.random()
        assert got.hex() == want.hex(), f"seed {seed}: random() #{k}"
    for k in range(700):
        got = fx(driver.ask("gauss", 0.0, 1.0).words[0])
        want = r.gauss(0.0, 1.0)
        assert got.hex() == want.hex(), f"seed {seed}: gauss() #{k}"
    assert_generator_state(driver, r, f"seed {seed}, after the draws")


@QUICK
@given(seed=st.integers(INT64_MIN, INT64_MAX) | st.integers(INT32_MIN, INT32_MAX),
       ops=st.lists(st.just(("random",))
                    | st.tuples(st.just("gauss"), finite(-1e3, 1e3), finite(-10.0, 10.0))
                    | st.tuples(st.just("gauss"), st.just(0.0), log_uniform(1e-3, 2.0)),
                    min_size=1, max_size=60))
def test_generator_interleaved(driver, seed, ops):
    """random() and gauss(mu, sigma) interleaved: gauss_next survives a random() call, as in
    Python."""
    r = random.Random(seed)
    assert driver.ask("seed", seed).ok
    for k, op in enumerate(ops):
        if op[0] == "random":
            want = r.random()
            got = fx(driver.ask("random").words[0])
        else:
            want = r.gauss(op[1], op[2])
            got = fx(driver.ask("gauss", float(op[1]), float(op[2])).words[0])
        assert got.hex() == want.hex(), f"seed {seed}, op {k} {op}"
    assert_generator_state(driver, r, f"seed {seed} after {ops}")


# ------------------------------------------------------------------ the driver's repr

REPR_CASES = [0.0, -0.0, 1.0, -1.0, 0.1, 1e16, 1e15, 9999999999999998.0, 1e-4, 1e-5,
              0.00012345, 123456789012345.6, 5e-324, -5e-324, 2.2250738585072014e-308,
              1.7976931348623157e308, math.inf, -math.inf, math.nan, 0.999, 10000.0, 0.001,
              2.0 ** 63, 0.1 + 0.2, 1 / 3]


@pytest.mark.parametrize("x", REPR_CASES)
def test_driver_repr_matches_python(driver, x):
    assert driver.ask("repr", x).words == [repr(x)]


def test_driver_repr_powers_of_two(driver):
    """At powers of two the rounding interval is lopsided: the shortest digits are not always
    the correctly rounded ones of that length."""
    for k in range(-1074, 1024):
        x = 2.0 ** k
        assert driver.ask("repr", x).words == [repr(x)], k


@QUICK
@given(x=st.floats(allow_nan=True, allow_infinity=True))
def test_driver_repr_any_float(driver, x):
    assert driver.ask("repr", x).words == [repr(x)]


# ------------------------------------------------------------------ build hygiene

def test_cores_compile_strictly_for_the_host(tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc is not None, "no C compiler"
    for source in CORE_SOURCES:
        out = tmp_path / (source.stem + ".o")
        run = subprocess.run([cc, *STRICT, "-ffp-contract=off", f"-I{CORE}", "-c", str(source),
                              "-o", str(out)], capture_output=True, text=True)
        assert run.returncode == 0, run.stderr
        assert run.stderr == "", run.stderr
        assert out.stat().st_size > 0


@pytest.mark.skipif(importlib.util.find_spec("ziglang") is None, reason="ziglang not installed")
def test_cores_compile_strictly_for_arm_musl(tmp_path):
    import sys

    for source in CORE_SOURCES:
        out = tmp_path / (source.stem + ".o")
        run = subprocess.run([sys.executable, "-m", "ziglang", "cc", "-target",
                              "arm-linux-musleabihf", *STRICT, f"-I{CORE}", "-c", str(source),
                              "-o", str(out)], capture_output=True, text=True)
        assert run.returncode == 0, run.stderr
        assert out.read_bytes()[:4] == b"\x7fELF"
        assert out.read_bytes()[18] == 40          # e_machine = EM_ARM


ALLOWED_INCLUDES = {"<math.h>", "<stdint.h>", "<stddef.h>", '"pyrandom.h"', '"motor_core.h"',
                    '"robot_core.h"', '"core_problem.h"', '"core_checks.h"'}
LIBM = {"pow", "exp", "expm1", "log", "sqrt", "cos", "sin", "sincos", "atan2", "fmod", "floor",
        "ceil", "copysign", "fabs"}


def test_cores_need_only_libm_and_keep_no_state(tmp_path):
    """Only <math.h>, <stdint.h>, <stddef.h> and the project headers; the objects call nothing
    but libm (no allocation, no I/O) and have no writable data (no global mutable state)."""
    for source in CORE_SOURCES + [CORE / n for n in ("pyrandom.h", "motor_core.h",
                                                      "robot_core.h", "core_checks.h")]:
        includes = set(re.findall(r"^\s*#\s*include\s*([<\"][^>\"]+[>\"])", source.read_text(),
                                  re.M))
        assert includes <= ALLOWED_INCLUDES, (source.name, includes - ALLOWED_INCLUDES)
    if shutil.which("nm") is None or shutil.which("objdump") is None:
        pytest.skip("binutils (nm, objdump) not available")
    own = {"motor_check_params", "motor_default_params", "motor_init", "motor_reset",
           "motor_step", "py_random_seed", "py_random_gauss", "py_random_random"}
    for opt in ("-O0", "-O2"):
        for source in CORE_SOURCES:
            out = tmp_path / f"{source.stem}{opt}.o"
            subprocess.run(["gcc", opt, "-std=c99", "-ffp-contract=off", f"-I{CORE}", "-c",
                            str(source), "-o", str(out)], check=True)
            symbols = subprocess.run(["nm", "-u", str(out)], capture_output=True, text=True,
                                     check=True).stdout.split()
            external = {s for s in symbols if s != "U"} - own
            assert external <= LIBM, (source.name, opt, external - LIBM)
            # writable sections: .data / .bss (.data.rel.ro holds the const tables of string
            # pointers: read-only once relocated)
            heads = subprocess.run(["objdump", "-h", str(out)], capture_output=True, text=True,
                                   check=True).stdout.splitlines()
            sizes = {f[1]: int(f[2], 16) for f in (line.split() for line in heads)
                     if len(f) >= 7 and f[0].isdigit()}
            assert ".text" in sizes and sizes[".text"] > 0, heads
            writable = {name: size for name, size in sizes.items() if size
                        and (name.startswith((".data", ".bss")) and not
                             name.startswith(".data.rel.ro"))}
            assert not writable, (source.name, opt, writable)


def test_unoptimised_build_gives_the_same_numbers(tmp_path, driver):
    """-O0 and -O2 builds (the FMU may be built either way) agree with each other and with
    Python on a mixed run."""
    slow = Driver(compile_driver(tmp_path, "-O0"))
    try:
        rng = random.Random(3)
        p = RobotParams(left=MotorParams(coulomb_nm=0.2, noise_std_rad_s=0.5, seed=11),
                        right=MotorParams(tau_m_s=0.004, tau_a_s=0.005, coulomb_nm=0.05,
                                          noise_std_rad_s=0.1, seed=-11))
        b = DiffDriveRobot(p)
        for d in (slow, driver):
            assert d.ask("robot", *robot_words(p)).ok
        for k in range(300):
            op = (rng.choice([1e-6, 0.01, 0.02, 0.3]), rng.uniform(-13, 13),
                  rng.uniform(-2, 2), rng.uniform(-0.3, 0.3), 0.0, k % 2)
            b.step(*op[:5], sample=bool(op[5]))
            a0, a2 = slow.ask("rstep", *op), driver.ask("rstep", *op)
            assert a0.line == a2.line, op
            assert_robot(a0, b, lambda: f"-O0 build, op {k} {op}")
    finally:
        slow.close()
