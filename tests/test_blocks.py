"""Timing and network models in blocks: the same instants, losses and delays, bit for bit, as all
at once (or one packet at a time), for any block size."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.network import Delay, Loss
from cosim.scenario import DelaySpec, LossSpec
from cosim.timing import FixedTiming, ReplayTiming, TimingError, UniformTiming

sizes = st.sampled_from([1, 2, 3, 17, 256, 4096])


def joined(blocks) -> np.ndarray:
    blocks = list(blocks)
    for a, b in zip(blocks, blocks[1:]):
        assert a[-1] == b[0]                       # consecutive blocks share their boundary
    assert all(len(b) >= 2 for b in blocks)
    return np.concatenate([blocks[0]] + [b[1:] for b in blocks[1:]])


@settings(max_examples=150, deadline=None)
@given(lo=st.floats(1e-3, 0.05), ratio=st.floats(1.0, 20.0), duration=st.floats(1e-6, 60.0),
       seed=st.integers(0, 2**32 - 1), size=sizes)
def test_uniform_timing_in_blocks_is_the_same_instants(lo, ratio, duration, seed, size):
    model = UniformTiming(lo, lo * ratio, seed=np.random.SeedSequence(seed))
    assert np.array_equal(joined(model.chunks(duration, size)), model.points(duration))


@settings(max_examples=100, deadline=None)
@given(step=st.floats(1e-3, 1.0), duration=st.floats(1e-6, 100.0), size=sizes)
def test_fixed_timing_in_blocks_is_the_same_instants(step, duration, size):
    model = FixedTiming(step)
    assert np.array_equal(joined(model.chunks(duration, size)), model.points(duration))


def test_replay_timing_in_blocks(tmp_path):
    f = tmp_path / "t.csv"
    f.write_text("t\n" + "\n".join(str(0.01 * k + 0.001 * (k % 3)) for k in range(1000)))
    model = ReplayTiming(str(f))
    assert np.array_equal(joined(model.chunks(5.0, 64)), model.points(5.0))
    with pytest.raises(TimingError, match="chunk size = 0"):
        list(model.chunks(5.0, 0))


def test_a_long_run_needs_one_block_at_a_time():
    """10 million points at 20 ms are never all in memory: each block holds `size` intervals."""
    blocks = UniformTiming(0.01, 0.03, seed=1).chunks(2e5, 4096)
    first = next(blocks)
    assert len(first) == 4097 and first[0] == 0.0
    assert all(len(b) <= 4097 for _, b in zip(range(50), blocks))


loss_specs = st.builds(
    LossSpec, kind=st.sampled_from(["none", "bernoulli", "gilbert_elliott"]),
    p=st.floats(0, 1), p_gb=st.floats(0, 0.5), p_bg=st.floats(0.01, 1), loss_good=st.floats(0, 0.2),
    loss_bad=st.floats(0, 1), outages=st.sampled_from([(), ((0.5, 0.9),), ((0.1, 0.2), (3.0, 4.0))]))


@settings(max_examples=120, deadline=None)
@given(spec=loss_specs, seed=st.integers(0, 1000), cuts=st.lists(st.integers(1, 700), min_size=1, max_size=8))
def test_losses_in_blocks_are_the_packets_one_at_a_time(spec, seed, cuts):
    times = np.cumsum(np.random.default_rng(seed).uniform(0.005, 0.03, 2000))
    one, many = Loss(spec, np.random.SeedSequence(seed)), Loss(spec, np.random.SeedSequence(seed))
    want = [one.lost(float(t)) for t in times]
    got, k = [], 0
    for n in cuts * 10:
        if k >= len(times):
            break
        got += many.draw(times[k:k + n]).tolist()
        k += n
    got += many.draw(times[k:]).tolist()
    assert got == want and (many.n_sent, many.n_lost) == (one.n_sent, one.n_lost)


@settings(max_examples=60, deadline=None)
@given(kind=st.sampled_from(["none", "fixed", "uniform"]), seed=st.integers(0, 1000),
       cuts=st.lists(st.integers(1, 1500), min_size=1, max_size=5))
def test_delays_in_blocks_are_the_packets_one_at_a_time(kind, seed, cuts):
    spec = DelaySpec(kind=kind, value=0.004, min=0.001, max=0.02)
    one, many = Delay(spec, np.random.SeedSequence(seed)), Delay(spec, np.random.SeedSequence(seed))
    want = [one() for _ in range(3000)]
    got = []
    for n in cuts * 10:
        got += many.draw(min(n, 3000 - len(got))).tolist()
        if len(got) >= 3000:
            break
    got += many.draw(3000 - len(got)).tolist()
    assert got == want
