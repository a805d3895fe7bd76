"""Property-based tests (hypothesis) of the timing models (cosim/timing.py) and of the loss and
delay models of a link (cosim/network.py).

Statistical bounds (every one chosen so that a correct model fails it with probability <= ~1e-6
per example, and the statistical tests are also derandomized, so they are reproducible):

* sums of independent bounded draws (Bernoulli losses, uniform intervals and delays): Bernstein's
  inequality P(|S - E S| >= x) <= 2 exp(-x^2 / (2 (V + M x / 3))), V the variance of the sum,
  M the bound of |X - E X|, solved for x at DELTA = 1e-6. For large n it is about 5.4 sigma;
  unlike "5 sigma" it stays valid when n p is small (p near 0 or 1);
* empirical distributions (uniform intervals, uniform delays): the Dvoretzky-Kiefer-Wolfowitz
  inequality P(sup |F_n - F| > eps) <= 2 exp(-2 n eps^2), at DELTA;
* Gilbert-Elliott (dependent losses): the exact variance of the number of losses of the
  stationary chain (derived below), 6 sigma, plus the exact bias of starting in the good state;
  n >> the mixing time 1 / (p_gb + p_bg) <= 10 packets, so the CLT holds well.

Seeds are numpy SeedSequences, as cosim/master.py passes them.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from cosim.network import Delay, Link, Loss
from cosim.scenario import DelaySpec, LinkSpec, LossSpec
from cosim.timing import FixedTiming, ReplayTiming, TimingError, UniformTiming

EPS = float(np.finfo(float).eps)
DELTA = 1e-6                       # admitted false-failure probability of one statistical check
LOG_TERM = math.log(2.0 / DELTA)   # ln(2 / delta), ~14.5

# database=None: no .hypothesis/ directory written into the repository by these tests
PROPERTY = settings(max_examples=60, deadline=None, database=None)
STATISTICAL = settings(max_examples=12, deadline=None, database=None, derandomize=True)

seeds = st.integers(min_value=0, max_value=2**63 - 1)


def ss(seed: int) -> np.random.SeedSequence:
    return np.random.SeedSequence(seed)


def bernstein(variance_of_sum: float, bound: float) -> float:
    """x with P(|S - E S| >= x) <= DELTA for a sum of independent X_i, |X_i - E X_i| <= bound."""
    a = LOG_TERM * bound / 3.0
    return a + math.sqrt(a * a + 2.0 * LOG_TERM * variance_of_sum)


def dkw(n: int) -> float:
    """eps with P(sup |F_n - F| > eps) <= DELTA (Dvoretzky-Kiefer-Wolfowitz, Massart)."""
    return math.sqrt(LOG_TERM / (2.0 * n))


def ks_uniform(x: np.ndarray) -> float:
    """sup |F_n - F| of samples x against the Uniform(0, 1) distribution function."""
    x = np.sort(np.clip(x, 0.0, 1.0))
    n = len(x)
    i = np.arange(1, n + 1)
    return float(max(np.max(i / n - x), np.max(x - (i - 1) / n)))


def bits(a) -> bytes:
    return np.asarray(a, dtype=float).tobytes()


# =============================================================================== FixedTiming
ratios = st.one_of(
    st.floats(min_value=1e-6, max_value=2e4),
    # durations within +-1e-8 relative of a whole number of steps: exercises the 1e-9 guard
    st.builds(lambda k, d: k * (1.0 + d), st.integers(1, 20000), st.floats(-1e-8, 1e-8)),
)


@PROPERTY
@given(step=st.floats(min_value=1e-4, max_value=10.0), ratio=ratios)
@example(step=0.01, ratio=1000.0)
@example(step=0.1, ratio=3.0)
@example(step=0.02, ratio=500.0)
@example(step=0.3, ratio=1.0 / 3.0)
def test_fixed_timing_points(step, ratio):
    duration = step * ratio
    t = FixedTiming(step).points(duration)
    h = np.diff(t)
    assert len(t) >= 2
    assert t[0] == 0.0
    assert t[-1] == duration
    assert np.all(h > 0.0), "points must increase strictly"
    # t_k = k * step rounded: each interval is step within the rounding of t (a few ulps)
    tol = 4.0 * EPS * duration
    assert np.all(np.abs(h[:-1] - step) <= tol), np.max(np.abs(h[:-1] - step))
    # last interval: shorter (clipped), or longer only by a remainder the model absorbs
    # (< 1e-9 step, so that rounding noise in duration / step never makes a sliver interval)
    assert 0.0 < h[-1] <= step * (1.0 + 1e-9) + tol


@pytest.mark.parametrize("step,duration", [(1.0, 1e-10), (0.01, 5e-12)])
def test_fixed_timing_duration_far_below_step_still_gives_one_interval(step, duration):
    t = FixedTiming(step).points(duration)
    assert list(t) == [0.0, duration]


def test_fixed_timing_rejects_bad_values():
    for bad in (0.0, -0.01, math.nan, math.inf):
        with pytest.raises(TimingError):
            FixedTiming(bad)
        with pytest.raises(TimingError):
            FixedTiming(0.01).points(bad)


# ============================================================================= UniformTiming
@st.composite
def uniform_bounds(draw, min_width=None):
    """(min, max): max = min (1 + width), width 0 (degenerate) or up to 10."""
    lo = draw(st.floats(min_value=1e-3, max_value=1.0))
    if min_width is None:
        width = draw(st.one_of(st.just(0.0), st.floats(min_value=1e-6, max_value=10.0)))
    else:
        width = draw(st.floats(min_value=min_width, max_value=10.0))
    return lo, lo * (1.0 + width)


@PROPERTY
@given(bounds=uniform_bounds(), ratio=st.floats(min_value=1e-3, max_value=2e4), seed=seeds)
@example(bounds=(0.01, 0.03), ratio=1000.0, seed=1)
@example(bounds=(0.01, 0.15), ratio=2000.0, seed=0)
@example(bounds=(0.1, 0.1), ratio=10.0, seed=3)
def test_uniform_timing_points(bounds, ratio, seed):
    lo, hi = bounds
    duration = lo * ratio
    t = UniformTiming(lo, hi, seed=ss(seed)).points(duration)
    h = np.diff(t)
    assert len(t) >= 2
    assert t[0] == 0.0
    assert t[-1] == duration
    assert np.all(h > 0.0), "points must increase strictly"
    # t is a cumulative sum: an interval read back from it differs from the drawn one by
    # the rounding of t (ulps of the duration)
    tol = 4.0 * EPS * (duration + hi)
    assert np.all(h[:-1] >= lo - tol), np.min(h[:-1])
    assert np.all(h[:-1] <= hi + tol), np.max(h[:-1])
    assert 0.0 < h[-1] <= hi + tol               # the last one is clipped, never stretched


@PROPERTY
@given(bounds=uniform_bounds(), ratio=st.floats(min_value=1e-3, max_value=2e3), seed=seeds)
def test_uniform_timing_same_seed_same_points(bounds, ratio, seed):
    lo, hi = bounds
    duration = lo * ratio
    seq = ss(seed)
    a = UniformTiming(lo, hi, seed=seq).points(duration)
    b = UniformTiming(lo, hi, seed=seq).points(duration)          # the same SeedSequence again
    c = UniformTiming(lo, hi, seed=ss(seed)).points(duration)     # a fresh one, same entropy
    assert bits(a) == bits(b) == bits(c)


@PROPERTY
@given(bounds=uniform_bounds(min_width=1e-3), seeds2=st.lists(seeds, min_size=2, max_size=2, unique=True))
def test_uniform_timing_different_seed_different_intervals(bounds, seeds2):
    lo, hi = bounds
    duration = 50 * hi                                           # >= 50 complete intervals
    h1 = np.diff(UniformTiming(lo, hi, seed=ss(seeds2[0])).points(duration))[:-1]
    h2 = np.diff(UniformTiming(lo, hi, seed=ss(seeds2[1])).points(duration))[:-1]
    m = min(len(h1), len(h2))
    assert m >= 49
    # (hi - lo) >= 1e-3 lo: > 4e11 representable values: a coincidence has probability < 1e-10
    assert np.count_nonzero(h1[:m] == h2[:m]) == 0


@STATISTICAL
@given(bounds=uniform_bounds(min_width=1e-2), seed=seeds)
@example(bounds=(0.01, 0.03), seed=1)
@example(bounds=(0.01, 0.5), seed=2)
def test_uniform_timing_intervals_are_uniform(bounds, seed):
    lo, hi = bounds
    n_target = 20000
    t = UniformTiming(lo, hi, seed=ss(seed)).points(n_target * (lo + hi) / 2.0)
    h = np.diff(t)[:-1]                                          # the clipped last one excluded
    n = len(h)
    assert n > 0.9 * n_target
    # mean -> (lo + hi) / 2: Bernstein, Var = n (hi - lo)^2 / 12, |X - EX| <= (hi - lo) / 2
    # (excluding the interval that crosses the end biases the mean by O((hi - lo) / n) only)
    bound = bernstein(n * (hi - lo) ** 2 / 12.0, (hi - lo) / 2.0) / n
    assert abs(h.mean() - (lo + hi) / 2.0) <= bound
    # the whole distribution: Kolmogorov-Smirnov distance to U[lo, hi] within the DKW bound
    assert ks_uniform((h - lo) / (hi - lo)) <= dkw(n)


@pytest.mark.parametrize("h,duration", [(0.1, 1.0), (0.01, 10.0)])
def test_uniform_timing_with_min_equal_max_is_fixed_timing(h, duration):
    u = UniformTiming(h, h, seed=ss(1)).points(duration)
    f = FixedTiming(h).points(duration)
    assert len(u) == len(f)
    assert np.diff(u)[-1] > 1e-9 * h


def test_uniform_timing_rejects_bad_bounds():
    for lo, hi in ((0.0, 0.01), (-0.01, 0.01), (0.02, 0.01), (0.01, math.inf), (math.nan, 0.01)):
        with pytest.raises(TimingError):
            UniformTiming(lo, hi)


# ============================================================================== ReplayTiming
_counter = itertools.count()


@pytest.fixture(scope="module")
def replay_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("replay")


def _new_path(directory):
    return directory / f"times_{next(_counter)}.csv"


HEADER_WORDS = ("time", "t_s", "timestamp", "value", "x", "omega_meas", "sample")
OTHER_CELLS = ("0", "1", "-2.5", "1e-300", "3.14159", "abc", "nan", "x_1", "123456789")
SEPARATORS = (",", ", ", " ", "\t", " , ")
NEWLINES = ("\n", "\r\n")


@st.composite
def table_layout(draw):
    """Columns, the time column, a header or not, separator and line ending."""
    n_cols = draw(st.integers(1, 4))
    column = draw(st.integers(0, n_cols - 1))
    sep = draw(st.sampled_from(SEPARATORS))
    header = draw(st.booleans())
    header_cells = [draw(st.sampled_from(HEADER_WORDS)) for _ in range(n_cols)]
    newline = draw(st.sampled_from(NEWLINES))
    trailing_blank = draw(st.booleans())
    others = draw(st.lists(st.sampled_from(OTHER_CELLS), min_size=n_cols, max_size=n_cols))
    return dict(n_cols=n_cols, column=column, sep=sep, header=header and header_cells,
                newline=newline, trailing_blank=trailing_blank, others=others)


def write_table(path, cells_of_time_column, layout):
    """One row per entry of ``cells_of_time_column`` (strings), other columns filled."""
    rows = []
    if layout["header"]:
        rows.append(layout["sep"].join(layout["header"]))
    for k, cell in enumerate(cells_of_time_column):
        row = [layout["others"][(k + j) % layout["n_cols"]] for j in range(layout["n_cols"])]
        row[layout["column"]] = cell
        rows.append(layout["sep"].join(row))
    text = layout["newline"].join(rows)
    if rows:
        text += layout["newline"]
    if layout["trailing_blank"]:
        text += layout["newline"]
    path.write_bytes(text.encode())
    return path


finite_times = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False)
increasing_times = st.one_of(
    # arbitrary strictly increasing values (clusters, sign changes, subnormals...)
    st.lists(finite_times, min_size=2, max_size=40, unique=True).map(sorted),
    # recorded-looking: a start and positive intervals
    st.tuples(st.floats(min_value=-100.0, max_value=1e3),
              st.lists(st.floats(min_value=1e-4, max_value=0.5), min_size=1, max_size=60))
    .map(lambda a: list(a[0] + np.cumsum([0.0] + a[1]))),
).map(lambda xs: [float(x) for x in xs]).filter(lambda xs: all(b > a for a, b in zip(xs, xs[1:])))


def _band(end):
    # the model accepts a time up to 1e-12 * max(1, |end|) past first + duration, so that a
    # duration equal to a sample's offset keeps that sample despite the rounding of first + duration
    return 1e-12 * max(1.0, abs(end))


@PROPERTY
@given(times=increasing_times, layout=table_layout(), data=st.data())
def test_replay_timing_points_are_the_file_times_up_to_the_duration(replay_dir, times, layout, data):
    path = write_table(_new_path(replay_dir), [repr(x) for x in times], layout)
    t = np.array(times)
    span = t[-1] - t[0]
    mode = data.draw(st.sampled_from(("free", "exact", "between")))
    if mode == "exact":                                  # duration = the offset of sample k
        k = data.draw(st.integers(1, len(t) - 1))
        duration = t[k] - t[0]
    elif mode == "between":                              # end between two samples, or past all
        k = data.draw(st.integers(1, len(t)))
        hi = t[k] if k < len(t) else t[-1] + 1.0
        duration = t[k - 1] - t[0] + data.draw(st.floats(0.0, 1.0, exclude_max=True)) * (hi - t[k - 1])
    else:
        duration = data.draw(st.floats(min_value=1e-9, max_value=2.0 * span + 1.0))
    assume(duration > 0.0 and math.isfinite(duration))
    end = t[0] + duration
    model = ReplayTiming(str(path), layout["column"])

    if t[1] > end + _band(end):
        with pytest.raises(TimingError) as exc:
            model.points(duration)
        assert str(path) in str(exc.value)
        return
    try:
        p = model.points(duration)
    except TimingError:
        assert t[1] > end, "the first interval ends within the duration, yet it was refused"
        return
    m = len(p)
    assert m >= 2
    assert bits(p) == bits(t[:m]), "not exactly (bit for bit) a prefix of the file's times"
    assert p[-1] <= end + _band(end)
    if m < len(t):
        assert t[m] > end, "a time <= first + duration was dropped"
    if mode == "exact":
        assert m >= k + 1, "a duration equal to a sample's offset must keep that sample"
    np.testing.assert_array_equal(model.load(), t)


@PROPERTY
@given(times=increasing_times, layout=table_layout(), data=st.data())
def test_replay_timing_refuses_non_monotonic_files(replay_dir, times, layout, data):
    i = data.draw(st.integers(1, len(times) - 1))
    times = list(times)
    if data.draw(st.booleans()):
        times[i] = times[i - 1]                           # a repeated time
    else:
        times[i - 1], times[i] = times[i], times[i - 1]   # two times swapped
    path = write_table(_new_path(replay_dir), [repr(x) for x in times], layout)
    with pytest.raises(TimingError) as exc:
        ReplayTiming(str(path), layout["column"]).points(1e6)   # no duration-related error possible
    assert str(path) in str(exc.value)
    assert "increase" in str(exc.value)


@PROPERTY
@given(times=increasing_times, layout=table_layout(), data=st.data())
def test_replay_timing_refuses_non_finite_times(replay_dir, times, layout, data):
    cells = [repr(x) for x in times]
    i = data.draw(st.integers(0, len(cells)))
    cells.insert(i, data.draw(st.sampled_from(("nan", "inf", "-inf", "NaN", "Infinity", "-Infinity"))))
    path = write_table(_new_path(replay_dir), cells, layout)
    with pytest.raises(TimingError) as exc:
        ReplayTiming(str(path), layout["column"]).points(1e6)
    assert str(path) in str(exc.value)


@PROPERTY
@given(layout=table_layout(), n_rows=st.integers(0, 1), time=finite_times)
def test_replay_timing_refuses_empty_and_single_row_files(replay_dir, layout, n_rows, time):
    path = write_table(_new_path(replay_dir), [repr(time)] * n_rows, layout)
    with pytest.raises(TimingError) as exc:
        ReplayTiming(str(path), layout["column"]).points(1.0)
    assert str(path) in str(exc.value)


@PROPERTY
@given(times=increasing_times, layout=table_layout(), frac=st.floats(0.01, 0.99))
def test_replay_timing_refuses_a_duration_shorter_than_the_first_interval(replay_dir, times, layout, frac):
    t = np.array(times)
    duration = frac * (t[1] - t[0])
    assume(duration > 0.0 and t[1] > t[0] + duration + _band(t[0] + duration))
    path = write_table(_new_path(replay_dir), [repr(x) for x in times], layout)
    with pytest.raises(TimingError) as exc:
        ReplayTiming(str(path), layout["column"]).points(duration)
    assert str(path) in str(exc.value)


def test_replay_timing_names_a_missing_file(replay_dir):
    path = replay_dir / "no_such_file.csv"
    with pytest.raises(TimingError) as exc:
        ReplayTiming(str(path)).points(1.0)
    assert str(path) in str(exc.value)


def test_replay_timing_epoch_timestamps_are_truncated_at_the_duration(replay_dir):
    t0 = 1.7e9
    times = [t0 + 0.01 * k for k in range(101)] + [t0 + 1.001]
    path = write_table(_new_path(replay_dir), [repr(x) for x in times],
                       dict(n_cols=1, column=0, sep=",", header=False, newline="\n",
                            trailing_blank=False, others=["0"]))
    p = ReplayTiming(str(path)).points(1.0)
    assert p[-1] <= p[0] + 1.0 + 4 * np.spacing(p[0] + 1.0)


def test_replay_timing_csv_with_an_empty_field_before_the_time_column(replay_dir):
    path = _new_path(replay_dir)
    path.write_text("note,flag,time\n,1,0.0\n,1,0.5\n,0,1.0\n")
    np.testing.assert_array_equal(ReplayTiming(str(path), 2).points(1.0), [0.0, 0.5, 1.0])


# ====================================================================================== Loss
def losses(loss: Loss, times) -> np.ndarray:
    return np.array([loss.lost(t) for t in times], dtype=bool)


probabilities = st.floats(min_value=0.0, max_value=1.0)


@STATISTICAL
@given(p=probabilities, seed=seeds)
@example(p=0.0, seed=1)
@example(p=1.0, seed=1)
@example(p=0.1, seed=1)
@example(p=0.3, seed=2)
@example(p=1e-4, seed=3)
def test_bernoulli_loss_rate_converges_to_p(p, seed):
    n = 20000
    loss = Loss(LossSpec("bernoulli", p=p), ss(seed))
    lost = losses(loss, 0.02 * np.arange(n))
    k = int(lost.sum())
    assert loss.stationary_rate == p
    assert loss.n_sent == n and loss.n_lost == k
    # binomial count: Bernstein with Var = n p (1 - p), |X - p| <= 1
    assert abs(k - n * p) <= bernstein(n * p * (1.0 - p), 1.0)
    if p == 0.0:
        assert k == 0
    if p == 1.0:
        assert k == n


def ge_spec(p_gb, p_bg, loss_good, loss_bad, outages=()):
    return LossSpec("gilbert_elliott", p_gb=p_gb, p_bg=p_bg, loss_good=loss_good,
                    loss_bad=loss_bad, outages=tuple(outages))


def ge_count_bounds(n, p_gb, p_bg, loss_good, loss_bad):
    """(bias, variance) of the number of losses among n packets, the state starting good.

    The state X_k (bad = 1) is a two-state Markov chain with pi_bad = p_gb / (p_gb + p_bg) and
    second eigenvalue lam = 1 - p_gb - p_bg; packet k (k = 1..n, state updated before the draw)
    is lost with probability loss_bad or loss_good given X_k, independently given the states.
    Stationary: Var(L_k) = r (1 - r), Cov(L_i, L_{i+j}) = (loss_bad - loss_good)^2 pi_b pi_g lam^j,
    so Var(S_n) = n r (1 - r) + 2 c sum_{j=1}^{n-1} (n - j) lam^j.  Starting good,
    P(X_k = bad) = pi_b (1 - lam^k): E S_n - n r = -(loss_bad - loss_good) pi_b sum_k lam^k.
    """
    s = p_gb + p_bg
    pi_b = p_gb / s
    lam = 1.0 - s
    r = pi_b * loss_bad + (1.0 - pi_b) * loss_good
    c = (loss_bad - loss_good) ** 2 * pi_b * (1.0 - pi_b)
    j = np.arange(1, n, dtype=float)
    variance = n * r * (1.0 - r) + 2.0 * c * float(np.sum((n - j) * lam ** j))
    k = np.arange(1, n + 1, dtype=float)
    bias = -(loss_bad - loss_good) * pi_b * float(np.sum(lam ** k))
    return bias, max(variance, 0.0)


@STATISTICAL
@given(p_gb=st.floats(0.05, 1.0), p_bg=st.floats(0.05, 1.0), loss_good=probabilities,
       loss_bad=probabilities, seed=seeds)
@example(p_gb=0.05, p_bg=0.3, loss_good=0.0, loss_bad=1.0, seed=1)     # bursty
@example(p_gb=1.0, p_bg=1.0, loss_good=0.0, loss_bad=1.0, seed=1)      # alternating (lam = -1)
@example(p_gb=0.1, p_bg=0.1, loss_good=0.02, loss_bad=0.7, seed=4)
def test_gilbert_elliott_loss_rate_converges_to_the_stationary_rate(p_gb, p_bg, loss_good, loss_bad, seed):
    n = 20000
    loss = Loss(ge_spec(p_gb, p_bg, loss_good, loss_bad), ss(seed))
    lost = losses(loss, 0.02 * np.arange(n))
    k = int(lost.sum())
    assert loss.n_sent == n and loss.n_lost == k
    r = loss.stationary_rate
    pi_b = p_gb / (p_gb + p_bg)
    assert r == pytest.approx(pi_b * loss_bad + (1 - pi_b) * loss_good, rel=1e-12, abs=1e-15)
    bias, variance = ge_count_bounds(n, p_gb, p_bg, loss_good, loss_bad)
    # 6 sigma of the chain's own variance (bursts make it up to (1 + 2 (1 - s) / s) times the
    # binomial one), the exact transient bias, and 6 packets of slack for small counts
    assert abs(k - n * r) <= abs(bias) + 6.0 * math.sqrt(variance) + 6.0, (k, n * r, variance)


def test_gilbert_elliott_long_run_state_occupancy_and_bursts():
    """A long bursty run: loss rate, the time spent in the bad state, and the lengths of the bad
    and good sojourns (geometric, means 1 / p_bg and 1 / p_gb), each within 6 sigma."""
    p_gb, p_bg = 0.03, 0.25
    n = 200000
    loss = Loss(ge_spec(p_gb, p_bg, 0.0, 1.0), ss(2024))
    lost = np.empty(n, dtype=bool)
    bad = np.empty(n, dtype=bool)
    for i in range(n):
        lost[i] = loss.lost(0.01 * i)
        bad[i] = loss.bad
    np.testing.assert_array_equal(lost, bad)          # loss_bad = 1, loss_good = 0: lost == bad
    bias, variance = ge_count_bounds(n, p_gb, p_bg, 0.0, 1.0)
    assert abs(lost.sum() - n * loss.stationary_rate) <= abs(bias) + 6.0 * math.sqrt(variance) + 6.0
    # sojourns: split into runs, drop the first and the last (truncated)
    edges = np.flatnonzero(np.diff(bad.astype(np.int8))) + 1
    runs = np.diff(edges)
    states = bad[edges[:-1]]
    for state, p_leave in ((True, p_bg), (False, p_gb)):
        r = runs[states == state]
        mean, var = 1.0 / p_leave, (1.0 - p_leave) / p_leave ** 2
        assert len(r) > 1000
        assert abs(r.mean() - mean) <= 6.0 * math.sqrt(var / len(r)), (state, r.mean(), mean)


@pytest.mark.parametrize("spec,rate", [
    (ge_spec(0.0, 0.5, 0.0, 1.0), 0.0),     # never leaves the good state
    (ge_spec(0.0, 0.5, 1.0, 0.0), 1.0),     # ... in which every packet is lost
    (ge_spec(1.0, 0.0, 0.0, 1.0), 1.0),     # absorbed in the bad state at the first packet
    (LossSpec(), 0.0),
])
def test_degenerate_loss_models(spec, rate):
    loss = Loss(spec, ss(5))
    lost = losses(loss, np.arange(500) * 0.01)
    assert loss.stationary_rate == rate
    assert lost.mean() == rate


windows = st.lists(
    st.tuples(st.floats(0.0, 10.0), st.floats(1e-6, 3.0)).map(lambda w: (w[0], w[0] + w[1])),
    max_size=4)
loss_specs = st.one_of(
    st.just(LossSpec()),
    st.builds(lambda p: LossSpec("bernoulli", p=p), probabilities),
    st.builds(ge_spec, st.floats(0.0, 1.0), st.floats(0.01, 1.0), probabilities, probabilities),
)


@PROPERTY
@given(base=loss_specs, outages=windows, times=st.lists(st.floats(-1.0, 14.0), max_size=200),
       seed=seeds)
def test_outage_windows_lose_every_packet_inside_and_change_nothing_outside(base, outages, times, seed):
    # every window's edges are sent too: a <= t < b is lost, t = b is not (unless another window)
    times = sorted(times + [x for w in outages for x in w])
    spec = LossSpec(**{**base.__dict__, "outages": tuple(outages)})
    with_outages = losses(Loss(spec, ss(seed)), times)
    without = losses(Loss(base, ss(seed)), times)          # same seed, no windows
    inside = np.array([any(a <= t < b for a, b in outages) for t in times], dtype=bool)
    assert np.all(with_outages[inside])
    # outside the windows the same packets are lost: the windows do not shift the random stream
    np.testing.assert_array_equal(with_outages[~inside], without[~inside])
    if base.kind == "none":
        np.testing.assert_array_equal(with_outages, inside)


@PROPERTY
@given(spec=loss_specs, outages=windows, n=st.integers(0, 3000), seed=seeds)
def test_loss_counters_and_reproducibility(spec, outages, n, seed):
    spec = LossSpec(**{**spec.__dict__, "outages": tuple(outages)})
    times = 0.005 * np.arange(n)
    a, b = Loss(spec, ss(seed)), Loss(spec, ss(seed))
    la, lb = losses(a, times), losses(b, times)
    np.testing.assert_array_equal(la, lb)                  # same seed -> same losses
    assert a.n_sent == n
    assert a.n_lost == int(la.sum())
    assert 0 <= a.n_lost <= a.n_sent
    assert (a.n_sent, a.n_lost) == (b.n_sent, b.n_lost)


@PROPERTY
@given(p=st.floats(0.2, 0.8), seeds2=st.lists(seeds, min_size=2, max_size=2, unique=True))
def test_loss_different_seeds_different_losses(p, seeds2):
    times = 0.01 * np.arange(400)
    a = losses(Loss(LossSpec("bernoulli", p=p), ss(seeds2[0])), times)
    b = losses(Loss(LossSpec("bernoulli", p=p), ss(seeds2[1])), times)
    assert not np.array_equal(a, b)           # equal with probability <= (1 - 2 p (1 - p))^400 < 1e-55


# ===================================================================================== Delay
@PROPERTY
@given(value=st.floats(0.0, 1.0), seed=seeds, n=st.integers(1, 500))
def test_fixed_delay_is_constant(value, seed, n):
    d = Delay(DelaySpec("fixed", value=value), ss(seed))
    assert all(d() == value for _ in range(n))


def test_no_delay_is_zero():
    d = Delay(DelaySpec(), ss(0))
    assert all(d() == 0.0 for _ in range(100))


@PROPERTY
@given(lo=st.floats(0.0, 1.0), width=st.one_of(st.just(0.0), st.floats(0.0, 1.0)), seed=seeds,
       n=st.integers(1, 3000))
def test_uniform_delay_within_bounds_and_reproducible(lo, width, seed, n):
    hi = lo + width
    spec = DelaySpec("uniform", min=lo, max=hi)
    a, b = Delay(spec, ss(seed)), Delay(spec, ss(seed))
    x = np.array([a() for _ in range(n)])
    y = np.array([b() for _ in range(n)])
    assert bits(x) == bits(y)
    assert np.all(x >= lo) and np.all(x <= hi)
    if hi == lo:
        assert np.all(x == lo)


@STATISTICAL
@given(lo=st.floats(0.0, 0.5), width=st.floats(1e-4, 0.5), seed=seeds)
@example(lo=0.0, width=0.02, seed=1)
def test_uniform_delay_is_uniform(lo, width, seed):
    hi = lo + width
    n = 20000
    d = Delay(DelaySpec("uniform", min=lo, max=hi), ss(seed))
    x = np.array([d() for _ in range(n)])
    assert abs(x.mean() - (lo + hi) / 2.0) <= bernstein(n * width ** 2 / 12.0, width / 2.0) / n
    assert ks_uniform((x - lo) / width) <= dkw(n)


# ====================================================================================== Link
@PROPERTY
@given(loss=loss_specs, delay=st.sampled_from((DelaySpec(), DelaySpec("fixed", value=0.01),
                                                DelaySpec("uniform", min=0.0, max=0.02))),
       seed=seeds, pattern=st.lists(st.booleans(), min_size=1, max_size=300))
def test_link_loss_and_delay_streams_are_separate_and_reproducible(loss, delay, seed, pattern):
    spec = LinkSpec(loss, delay)
    n_loss = sum(pattern)
    n_delay = len(pattern) - sum(pattern)
    # reference: all losses first, then all delays, on one link
    ref = Link(spec, ss(seed))
    ref_losses = [ref.loss.lost(0.01 * i) for i in range(n_loss)]
    ref_delays = [ref.delay() for _ in range(n_delay)]
    # the same seed, the calls interleaved as ``pattern`` says: the same values
    link = Link(spec, ss(seed))
    got_losses, got_delays = [], []
    for is_loss in pattern:
        if is_loss:
            got_losses.append(link.loss.lost(0.01 * len(got_losses)))
        else:
            got_delays.append(link.delay())
    assert got_losses == ref_losses
    assert bits(got_delays) == bits(ref_delays)
    assert link.ideal == (loss.kind == "none" and not loss.outages and delay.kind == "none")
