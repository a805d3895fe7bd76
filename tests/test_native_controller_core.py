"""The native C cores of the EMC and PI controllers (emc_fmu/native/core/emc_core.c, pi_core.c)
against the Python models (emc_fmu/emc.py, emc_fmu/pi.py), bit for bit.

tests/native/controller_driver.c is compiled once per module with the two cores; it reads one
command a line (hex floats in, hex floats out) and prints the whole controller state after
each, or the error message it builds from the core_problem as the Python models word it.
Every float is compared by its bits (float.hex, which also tells -0.0 from 0.0).
"""

from __future__ import annotations

import importlib.util
import math
import random
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from emc_fmu.discretize import EULER, EXACT
from emc_fmu.emc import EMCController, EMCParams
from emc_fmu.errors import ModelError
from emc_fmu.pi import PIController, PIParams

ROOT = Path(__file__).resolve().parent.parent
CORE = ROOT / "emc_fmu" / "native" / "core"
CORE_SOURCES = [CORE / "emc_core.c", CORE / "pi_core.c"]
DRIVER = ROOT / "tests" / "native" / "controller_driver.c"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]

# database=None: no .hypothesis/ directory written into the repository by these tests
PROPERTY = settings(max_examples=120, deadline=None, database=None)
LONG = settings(max_examples=15, deadline=None, database=None)

EMC_KEYS = ("omega_m", "x_d1", "x_d2", "y_bar", "v", "r_last", "e_bar", "e_m", "u", "u_bar",
            "u_trk", "u_d", "u_unsat", "interval_s")
PI_KEYS = ("y_last", "e", "u_p", "u_i", "u_trk", "u")
INT_KEYS = ("started", "n_updates", "n_lost", "saturated")


# ------------------------------------------------------------------ the driver

@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.fail("gcc is not on PATH: the native core tests need it")
    exe = tmp_path_factory.mktemp("controller_driver") / "controller_driver"
    subprocess.run(["gcc", "-O2", "-std=c99", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror",
                    f"-I{CORE}", str(DRIVER), *map(str, CORE_SOURCES), "-lm", "-o", str(exe)],
                   check=True, capture_output=True, text=True)
    return exe


def talk(driver, lines: list[str]) -> list[str]:
    out = subprocess.run([str(driver)], input="\n".join(lines) + "\n", capture_output=True,
                         text=True, check=True).stdout.splitlines()
    assert len(out) == len(lines), out[-3:]
    return out


def h(x: float) -> str:
    return float(x).hex()


def parse(line: str):
    """(status, message or None, state dict) of one answer of the driver."""
    parts = line.split("\t")
    assert parts[0] in ("ok", "err"), line
    message = parts[1] if parts[0] == "err" else None
    state = {}
    for item in parts[-1].split():
        key, value = item.split("=")
        state[key] = value if key == "kind" else int(value) if key in INT_KEYS else float.fromhex(value)
    return parts[0], message, state


# ------------------------------------------------------------------ the Python side

def emc_state(c: EMCController) -> dict:
    s = {k: getattr(c, k) for k in EMC_KEYS}
    s.update(kind="emc", started=int(c.t_last is not None), t_last=c.t_last or 0.0,
             w_bar0=c.w_bar[0], w_bar1=c.w_bar[1], w_bar2=c.w_bar[2], n_updates=c.n_updates,
             n_lost=c.n_lost, saturated=c.saturated)
    assert c.y_m is c.omega_m
    return s


def pi_state(c: PIController) -> dict:
    s = {k: getattr(c, k) for k in PI_KEYS}
    s.update(kind="pi", started=int(c.t_last is not None), t_last=c.t_last or 0.0,
             n_updates=c.n_updates, n_lost=c.n_lost)
    return s


def emc_command(p: EMCParams, omega_m0: float = 0.0, y_bar0: float = 0.0) -> str:
    xs = (p.tau_m_s, p.k_v, p.supply_v, p.mu_r, *p.mu_k, *p.mu_n,
          float(p.discretization == EXACT), float(bool(p.disturbance_rejection)), p.ts_initial_s,
          omega_m0, y_bar0)
    return "emc " + " ".join(h(x) for x in xs)


def pi_command(p: PIParams) -> str:
    return f"pi {h(p.kp)} {h(p.ki)} {h(p.supply_v)}"


class Twin:
    """A Python controller and the driver commands that should reproduce it: every call
    records the command line and what the C core must answer (status, message, state)."""

    def __init__(self, controller, first_line: str):
        self.c = controller
        self.state = emc_state if isinstance(controller, EMCController) else pi_state
        self.lines = [first_line]
        self.expected = [("ok", None, self.state(controller))]

    def update(self, t, y, r, valid=True):
        self.lines.append(f"update {h(t)} {h(y)} {h(r)} {int(bool(valid))}")
        before = dict(vars(self.c))
        try:
            u = self.c.update(t, y, r, valid)
        except ModelError as exc:
            # a refused call changes nothing, in the core as in the Python models: the state
            # before it is what both must show (restored in case a model ever regresses)
            vars(self.c).update(before)
            self.expected.append(("err", str(exc), self.state(self.c)))
            return None
        self.expected.append(("ok", None, self.state(self.c)))
        return u

    def reset(self):
        self.lines.append("reset")
        self.c.reset()
        self.expected.append(("ok", None, self.state(self.c)))

    def mismatches(self, driver) -> list[str]:
        """What the C core answered differently from the Python model (empty: bit for bit)."""
        return mismatches(self.lines, talk(driver, self.lines), self.expected)


def same(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return float(a).hex() == float(b).hex()
    return a == b


def mismatches(lines, answers, expected) -> list[str]:
    """The first command whose answer differs (status, message, keys or any value's bits),
    worded for the failure message; an empty list when every answer is as expected."""
    for i, (line, answer, (status, message, state)) in enumerate(zip(lines, answers, expected)):
        got_status, got_message, got = parse(answer)
        where = f"command {i}: {line!r}"
        if (got_status, got_message) != (status, message):
            return [f"{where}: C {got_status} {got_message!r} != Python {status} {message!r}"]
        if got.keys() != state.keys():
            return [f"{where}: C keys {sorted(got)} != Python keys {sorted(state)}"]
        bad = [f"{k}: C {float(got[k]).hex()} != Python {float(state[k]).hex()}"
               for k in state if not same(got[k], state[k])]
        if bad:
            return [f"{where}: " + "; ".join(bad)]
    return []


# ------------------------------------------------------------------ strategies

def maybe(default, strategy):
    return st.one_of(st.just(default), strategy)


DEFAULT_EMC = EMCParams()
eigenvalues = st.floats(-200.0, -0.05)

emc_params = st.builds(
    EMCParams,
    tau_m_s=maybe(DEFAULT_EMC.tau_m_s, st.floats(0.002, 2.0)),
    k_v=maybe(DEFAULT_EMC.k_v, st.floats(0.2, 5.0)),
    supply_v=maybe(DEFAULT_EMC.supply_v, st.floats(1.0, 48.0)),
    mu_r=maybe(DEFAULT_EMC.mu_r, eigenvalues),
    mu_k=maybe(DEFAULT_EMC.mu_k, st.tuples(eigenvalues, eigenvalues)),
    mu_n=maybe(DEFAULT_EMC.mu_n, st.tuples(eigenvalues, eigenvalues, eigenvalues)),
    discretization=st.sampled_from([EULER, EXACT]),
    disturbance_rejection=st.booleans(),
    ts_initial_s=maybe(0.02, st.floats(1e-6, 10.0)),
)
pi_params = st.builds(PIParams, kp=maybe(1.35, st.floats(0.0, 20.0)),
                      ki=maybe(11.25, st.floats(0.0, 200.0)), supply_v=maybe(12.0, st.floats(0.5, 48.0)))

start_times = st.one_of(st.just(0.0), st.floats(-100.0, 100.0), st.sampled_from([1e6, 1e9]))


@st.composite
def intervals(draw):
    k = draw(st.integers(0, 99))
    if k < 3:
        return draw(st.sampled_from([0.0, -0.0, -1e-6, -0.5]))     # not after: an error
    if k < 20:
        return draw(st.sampled_from([1e-6, 10.0]))
    if k < 35:
        return draw(st.floats(1e-6, 1e-3))
    if k < 45:
        return draw(st.floats(0.3, 10.0))
    return draw(st.floats(1e-3, 0.3))


@st.composite
def signals(draw, small):
    k = draw(st.integers(0, 99))
    if k < 2:
        return draw(st.sampled_from([math.nan, math.inf, -math.inf]))   # an error
    if k < 15:
        return draw(st.floats(-1e6, 1e6))                                # saturates
    return draw(st.floats(-small, small))


@st.composite
def operations(draw):
    """("update", dt, y, r, valid) and ("reset",) items; lost bursts of up to 60 samples."""
    ops = []
    for _ in range(draw(st.integers(1, 25))):
        k = draw(st.integers(0, 99))
        if k < 4:
            ops.append(("reset",))
        elif k < 14:
            dt, y, r = draw(intervals()), draw(signals(30.0)), draw(signals(20.0))
            ops += [("update", dt, y, r, False)] * draw(st.integers(1, 60))
        else:
            ops.append(("update", draw(intervals()), draw(signals(30.0)), draw(signals(20.0)),
                        draw(st.integers(0, 4)) > 0))
    return ops


def play(twin: Twin, t0: float, ops) -> Twin:
    t = t0
    for op in ops:
        if op[0] == "reset":
            twin.reset()
        else:
            _, dt, y, r, valid = op
            t_next = t + dt
            twin.update(t_next, y, r, valid)
            if twin.c.t_last == t_next:
                t = t_next
    return twin


# ------------------------------------------------------------------ bit-for-bit sequences

@PROPERTY
@given(p=emc_params, omega_m0=st.floats(-10.0, 10.0), y_bar0=st.floats(-10.0, 10.0),
       t0=start_times, ops=operations())
def test_emc_core_matches_python_bit_for_bit(driver, p, omega_m0, y_bar0, t0, ops):
    twin = Twin(EMCController(p, omega_m0, y_bar0), emc_command(p, omega_m0, y_bar0))
    assert not play(twin, t0, ops).mismatches(driver)


@PROPERTY
@given(p=pi_params, t0=start_times, ops=operations())
def test_pi_core_matches_python_bit_for_bit(driver, p, t0, ops):
    twin = Twin(PIController(p), pi_command(p))
    assert not play(twin, t0, ops).mismatches(driver)


def closed_loop(twin: Twin, rng: random.Random, n: int):
    """n samples in closed loop with a first-order motor (gain 1/k_v, time constant tau_p):
    irregular intervals from 1 us to 10 s, Gilbert-Elliott losses (long bursts), reference
    steps large enough to saturate, measurement noise, the odd reset."""
    tau_p, k_v = rng.uniform(0.01, 0.1), rng.uniform(0.8, 2.0)
    p_good_bad, p_bad_good = rng.uniform(0.0, 0.2), rng.uniform(0.01, 0.5)
    r_big = rng.choice([6.0, 6.0, 20.0, 200.0])
    ts_max = rng.choice([0.03, 0.03, 0.15])     # the paper's nominal range, or its widest
    p_extreme = rng.choice([0.0, 0.01, 0.1])
    t, omega, u, r, bad = rng.uniform(-10.0, 10.0), 0.0, 0.0, 0.0, False
    for k in range(n):
        x = rng.random() / p_extreme if p_extreme else 1.0
        dt = 1e-6 if x < 0.3 else 10.0 if x < 0.4 else 10.0 ** rng.uniform(-6.0, 1.0) if x < 1.0 \
            else rng.uniform(0.01, ts_max)
        t += dt
        a = math.exp(-dt / tau_p)
        omega = a * omega + (1.0 - a) * u / k_v
        if rng.random() < 0.02:
            r = rng.uniform(-r_big, r_big)
        bad = rng.random() >= p_bad_good if bad else rng.random() < p_good_bad
        y = omega + rng.gauss(0.0, 0.05)
        if k % 500 == 499 and rng.random() < 0.5:
            twin.reset()
            omega = u = 0.0
            continue
        got = twin.update(t, math.nan if bad and rng.random() < 0.5 else y, r, not bad)
        if got is not None:
            u = got
    return twin


@LONG
@given(p=emc_params, seed=st.integers(0, 2**32 - 1))
def test_emc_core_matches_python_over_long_closed_loop_runs(driver, p, seed):
    twin = closed_loop(Twin(EMCController(p), emc_command(p)), random.Random(seed), 1500)
    assert not twin.mismatches(driver)


@LONG
@given(p=pi_params, seed=st.integers(0, 2**32 - 1))
def test_pi_core_matches_python_over_long_closed_loop_runs(driver, p, seed):
    twin = closed_loop(Twin(PIController(p), pi_command(p)), random.Random(seed), 1500)
    assert not twin.mismatches(driver)


@pytest.mark.parametrize("method", [EULER, EXACT])
@pytest.mark.parametrize("seed", [7, 12])
def test_closed_loop_runs_exercise_saturation_and_lost_bursts(driver, method, seed):
    """The features the long runs are meant to cover really occur (no vacuous comparison)."""
    p = EMCParams(discretization=method)
    twin = closed_loop(Twin(EMCController(p), emc_command(p)), random.Random(seed), 3000)
    assert not twin.mismatches(driver)
    states = [s for _, _, s in twin.expected]
    assert {s["saturated"] for s in states} == {-1, 0, 1}
    assert 0.02 < sum(s["saturated"] != 0 for s in states) / len(states) < 0.9
    assert max(b["n_lost"] - a["n_lost"] for a, b in zip(states, states[30:])) >= 25
    intervals = [s["interval_s"] for s in states]
    assert min(intervals) < 1.1e-6 and max(intervals) > 9.9


# ------------------------------------------------------------------ defaults

def test_default_parameters_are_the_python_defaults(driver):
    emc, pi = ([float.fromhex(x).hex() for x in line.split()[1:]]
               for line in talk(driver, ["emc-default", "pi-default"]))
    p = EMCParams()
    assert emc == [h(p.tau_m_s), h(p.k_v), h(p.supply_v), h(p.mu_r), *map(h, p.mu_k), *map(h, p.mu_n),
                   h(p.discretization == EXACT), h(p.disturbance_rejection), h(p.ts_initial_s)]
    q = PIParams()
    assert pi == [h(q.kp), h(q.ki), h(q.supply_v)]


# ------------------------------------------------------------------ errors

BAD = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 5e-324, -1e300]
EMC_FIELDS = ["tau_m_s", "k_v", "supply_v", "mu_r", "mu_k0", "mu_k1", "mu_n0", "mu_n1", "mu_n2",
              "ts_initial_s", "omega_m0", "y_bar0"]
EMC_GOOD = dict(tau_m_s=0.036, k_v=1.4, supply_v=12.0, mu_r=-2.5, mu_k0=-2.5, mu_k1=-3.0,
                mu_n0=-14.0, mu_n1=-14.5, mu_n2=-15.0, ts_initial_s=0.02, omega_m0=0.5, y_bar0=-0.5)


def python_emc_error(v: dict):
    try:
        p = EMCParams(tau_m_s=v["tau_m_s"], k_v=v["k_v"], supply_v=v["supply_v"], mu_r=v["mu_r"],
                      mu_k=(v["mu_k0"], v["mu_k1"]), mu_n=(v["mu_n0"], v["mu_n1"], v["mu_n2"]),
                      ts_initial_s=v["ts_initial_s"])
        EMCController(p, v["omega_m0"], v["y_bar0"])
    except ModelError as exc:
        return str(exc)
    return None


def c_emc_error(driver, v: dict):
    xs = [v[k] for k in EMC_FIELDS[:9]] + [0.0, 1.0, v["ts_initial_s"], v["omega_m0"], v["y_bar0"]]
    status, message, _ = parse(talk(driver, ["emc " + " ".join(map(h, xs))])[0])
    return message if status == "err" else None


@pytest.mark.parametrize("field", EMC_FIELDS)
@pytest.mark.parametrize("bad", BAD)
def test_emc_parameter_errors_have_the_python_messages(driver, field, bad):
    v = dict(EMC_GOOD, **{field: bad})
    expected = python_emc_error(v)
    assert c_emc_error(driver, v) == expected
    if field in ("omega_m0", "y_bar0"):
        assert (expected is None) == math.isfinite(bad)


@settings(max_examples=150, deadline=None, database=None)
@given(st.fixed_dictionaries({k: st.one_of(st.just(g), st.sampled_from(BAD), st.floats())
                              for k, g in EMC_GOOD.items()}))
def test_emc_first_bad_parameter_is_reported_in_python_order(driver, v):
    assert c_emc_error(driver, v) == python_emc_error(v)


@settings(max_examples=100, deadline=None, database=None)
@given(st.fixed_dictionaries({k: st.one_of(st.just(g), st.sampled_from(BAD), st.floats())
                              for k, g in dict(kp=1.35, ki=11.25, supply_v=12.0).items()}))
def test_pi_parameter_errors_have_the_python_messages(driver, v):
    try:
        PIParams(**v)
        expected = None
    except ModelError as exc:
        expected = str(exc)
    status, message, _ = parse(talk(driver, [f"pi {h(v['kp'])} {h(v['ki'])} {h(v['supply_v'])}"])[0])
    assert (status, message) == ("ok" if expected is None else "err", expected)


@pytest.mark.parametrize("make", [lambda: Twin(EMCController(), emc_command(EMCParams())),
                                  lambda: Twin(PIController(), pi_command(PIParams()))],
                         ids=["emc", "pi"])
def test_run_time_errors_have_the_python_messages_and_change_nothing(driver, make):
    twin = make()
    twin.update(math.nan, 0.0, 0.0)         # t
    twin.update(0.0, 0.0, math.inf)         # r
    twin.update(0.0, -math.inf, 0.0)        # y
    twin.update(0.0, math.nan, 1.0, False)  # y ignored when lost
    twin.update(0.0, 0.5, 1.0)              # t not after t_last
    twin.update(-1e-300, 0.5, 1.0, False)   # pi.py once counted this lost sample
    twin.update(1e-3, 0.5, 1.0)
    twin.update(1e-3 + 1e-19, 0.7, 1.0)     # below the resolution of t: h = 0
    twin.update(-1e308, 0.5, 1.0)
    twin.reset()
    twin.update(-1e308, 0.5, 1.0)
    twin.update(1e308, 0.5, 1.0)            # h overflows: EMC "Ts = inf", PI integrates inf
    messages = [m for s, m, _ in twin.expected if s == "err"]
    assert len(messages) == 7 + isinstance(twin.c, EMCController)
    assert any("expected a time after the previous update" in m for m in messages)
    assert not twin.mismatches(driver)


def diverge(p: EMCParams, dt: float, y: float, driver, valid=True) -> str:
    twin = Twin(EMCController(p), emc_command(p))
    for k in range(2000):
        twin.update(k * dt, y, 1.0, valid or k == 0)
        if twin.expected[-1][0] == "err":
            twin.update(k * dt + 0.001, 0.0, 0.0)   # a failure changed nothing: carry on
            break
    assert not twin.mismatches(driver)
    return twin.expected[-2][1]


def test_divergence_message_with_the_forward_euler_hint(driver):
    # measurements lost after the first: open loop, |1 - Ts / tau_m| = 32 per step
    message = diverge(EMCParams(tau_m_s=0.03), 1.0, 1.0, driver, valid=False)
    assert message.startswith("internal model diverged: omega_m = ")
    assert message.endswith("> 2 tau_m = 0.06 s: use the exact discretisation or a larger design tau_m")


@pytest.mark.parametrize("method,dt", [(EULER, 0.01), (EXACT, 1.0), (EXACT, 0.01)])
def test_divergence_message_without_the_hint(driver, method, dt):
    message = diverge(EMCParams(discretization=method), dt, 1e308, driver)
    assert message.startswith("internal model diverged:") and message.endswith(f"interval of {dt!r} s")


# ------------------------------------------------------------------ number formatting

def test_repr_formatter_matches_python_on_edge_cases(driver):
    rng = random.Random(7)
    import struct
    xs = [2.0 ** k for k in range(-1074, 1024)] + [-(2.0 ** k) * 3 for k in range(-1074, 1022)]
    xs += [struct.unpack("<d", rng.getrandbits(64).to_bytes(8, "little"))[0] for _ in range(20000)]
    xs += [1e16, 9999999999999998.0, 1e-4, 0.0001 * 0.99999, 1e-5, 0.1, 123.0, 5e-324,
           sys.float_info.max, -0.0, 0.0, math.nan, math.inf, -math.inf]
    xs += [float(f"1e{k}") for k in range(-30, 30)] + [float(f"{rng.random():.{rng.randint(1, 17)}g}") for _ in range(5000)]
    got = talk(driver, [f"repr {h(x)}" for x in xs])
    assert [(g, x.hex()) for g, x in zip(got, xs) if g != repr(x)] == []


@settings(max_examples=40, deadline=None, database=None)
@given(st.lists(st.floats(), min_size=1, max_size=100))
def test_repr_formatter_matches_python(driver, xs):
    assert talk(driver, [f"repr {h(x)}" for x in xs]) == [repr(x) for x in xs]


@settings(max_examples=40, deadline=None, database=None)
@given(st.lists(st.floats(allow_nan=False), min_size=1, max_size=100))
def test_g4_formatter_matches_python(driver, xs):
    assert talk(driver, [f"g4 {h(x)}" for x in xs]) == [format(x, ".4g") for x in xs]


# ------------------------------------------------------------------ strict builds

def compile_strict(compiler: list[str], source: Path, out: Path, extra=()) -> subprocess.CompletedProcess:
    return subprocess.run([*compiler, *STRICT, *extra, "-c", str(source), "-o", str(out)],
                          capture_output=True, text=True)


@pytest.mark.parametrize("source", CORE_SOURCES, ids=lambda p: p.name)
def test_cores_compile_strictly_for_the_host(tmp_path, source):
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "no C compiler on PATH"
    done = compile_strict([cc], source, tmp_path / "core.o", ["-ffp-contract=off"])
    assert done.returncode == 0 and done.stderr == "", done.stderr


@pytest.mark.parametrize("source", CORE_SOURCES, ids=lambda p: p.name)
def test_cores_compile_strictly_for_arm_musl(tmp_path, source):
    if importlib.util.find_spec("ziglang") is None:
        pytest.skip("ziglang is not installed")
    done = compile_strict([sys.executable, "-m", "ziglang", "cc", "-target", "arm-linux-musleabihf"],
                          source, tmp_path / "core.o")
    assert done.returncode == 0 and done.stderr == "", done.stderr


@pytest.mark.parametrize("source", CORE_SOURCES, ids=lambda p: p.name)
def test_cores_use_only_libm_and_hold_no_mutable_state(tmp_path, source):
    """Only <math.h>, <stdint.h>, <stddef.h> and project headers; no writable data or bss; no
    call out of the object but libm (and what a compiler may emit for struct copies)."""
    includes = re.findall(r"^\s*#\s*include\s*([<\"][^>\"]+[>\"])", source.read_text(), re.M)
    assert set(includes) <= {"<math.h>", "<stdint.h>", "<stddef.h>", '"core_problem.h"',
                             '"core_checks.h"', '"emc_core.h"', '"pi_core.h"'}
    if shutil.which("nm") is None or shutil.which("objdump") is None:
        pytest.skip("binutils not installed")
    obj = tmp_path / "core.o"
    done = compile_strict(["gcc", "-O2"], source, obj, ["-ffp-contract=off"])
    assert done.returncode == 0, done.stderr
    undefined = set(subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True,
                                   check=True).stdout.split()) - {"U"}
    assert undefined <= {"exp", "expm1", "memcpy", "memset"}
    headers = subprocess.run(["objdump", "-h", str(obj)], capture_output=True, text=True,
                             check=True).stdout
    sizes = {m[0]: int(m[1], 16) for m in re.findall(r"^\s*\d+\s+(\S+)\s+([0-9a-f]+)", headers, re.M)}
    assert sizes.get(".data", 0) == 0 and sizes.get(".bss", 0) == 0, sizes


def test_python_reference_fields_cover_the_fmu_outputs():
    """The state compared above holds every output the FMU layer reads."""
    fmu_reads = {"u", "u_bar", "u_trk", "u_d", "omega_m", "e_m", "y_bar", "x_d1", "x_d2",
                 "interval_s", "saturated", "n_lost"}
    assert fmu_reads <= set(emc_state(EMCController()))
    assert {"u", "u_trk", "u_p", "u_i", "e", "n_lost"} <= set(pi_state(PIController()))
