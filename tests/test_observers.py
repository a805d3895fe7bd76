"""The observers of a run: metrics from blocks of rows (bit for bit the row-by-row sums),
results.csv through its writer process, results.npy, every k-th point, chosen columns."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.observers import CsvFile, Metrics, NpyFile, Results, ResultsError
from cosim.recorder import read_results
from cosim.scenario import MetricsSpec

COLUMNS = ["time", "interval", "p.y", "c.y_bar", "c.e_m", "c.u_trk", "c.y.lost", "q.y", "d.y_bar"]


def rows_of(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    h = rng.uniform(0.01, 0.03, n)
    t = np.concatenate(([0.0], np.cumsum(h)[:-1]))
    data = rng.standard_normal((n, len(COLUMNS))) * 3
    data[:, 0], data[:, 1] = t, h
    data[:, 6] = rng.random(n) < 0.2                       # lost flags 0/1
    return data


def reference_metrics(rows: np.ndarray, spec, lost_of) -> dict:
    """Row by row, in plain Python (what a run adding one row at a time computes)."""
    ix = {c: i for i, c in enumerate(COLUMNS)}
    acc = {"tr": [0, 0.0, 0.0], "me": [0, 0.0, 0.0, 0], "cmd": [0, 0.0]}
    h_sum, h_min, h_max = 0.0, math.inf, 0.0
    for row in rows.tolist():
        t, h = row[0], row[1]
        h_sum += h
        h_min, h_max = min(h_min, h), max(h_max, h)
        if t < spec.start:
            continue
        for r, o in spec.tracking:
            x = row[ix[r]] - row[ix[o]]
            acc["tr"][0] += 1
            acc["tr"][1] += x * x
            acc["tr"][2] = max(acc["tr"][2], abs(x))
        for e in spec.model_error:
            flag = lost_of.get(e)
            if flag is None or not row[ix[flag]]:
                x = row[ix[e]]
                acc["me"][0] += 1
                acc["me"][1] += x * x
                acc["me"][2] = max(acc["me"][2], abs(x))
                acc["me"][3] += abs(x) <= spec.encoder_resolution
        for c in spec.command:
            acc["cmd"][0] += 1
            acc["cmd"][1] += row[ix[c]] * row[ix[c]]
    n = len(rows)
    return {"rmse_tracking": math.sqrt(acc["tr"][1] / acc["tr"][0]) if acc["tr"][0] else None,
            "rmse_model_error": math.sqrt(acc["me"][1] / acc["me"][0]) if acc["me"][0] else None,
            "max_abs_model_error": acc["me"][2] if acc["me"][0] else None,
            "frac_model_error_within_resolution": acc["me"][3] / acc["me"][0] if acc["me"][0] else None,
            "rms_u_trk": math.sqrt(acc["cmd"][1] / acc["cmd"][0]) if acc["cmd"][0] else None,
            "n_steps": n, "mean_interval_s": h_sum / n, "min_interval_s": h_min,
            "max_interval_s": h_max, "t_start": float(rows[0, 0]),
            "t_end": float(rows[-1, 0] + rows[-1, 1])}


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 600), seed=st.integers(0, 10**6), start=st.sampled_from([0.0, 1.5, 100.0]),
       cuts=st.lists(st.integers(1, 200), min_size=1, max_size=6))
def test_metrics_from_blocks_are_the_row_by_row_sums_bit_for_bit(n, seed, start, cuts):
    spec = MetricsSpec(tracking=(("c.y_bar", "p.y"), ("d.y_bar", "q.y")), model_error=("c.e_m",),
                       command=("c.u_trk",), start=start, encoder_resolution=0.87)
    lost_of = {"c.e_m": "c.y.lost"}
    rows = rows_of(n, seed)
    m = Metrics(COLUMNS, spec, valid_flag_of=lost_of)
    k, i = 0, 0
    while k < n:
        size = cuts[i % len(cuts)]
        m.observe(rows[k:k + size], k)
        k, i = k + size, i + 1
    assert m.result() == reference_metrics(rows, spec, lost_of)


def test_every_kth_point_and_chosen_columns_across_blocks(tmp_path):
    rows = rows_of(1000, 1)
    r = Results(tmp_path, COLUMNS, formats=("csv", "npy"), every=7, chosen=[0, 1, 4])
    k = 0
    for size in (3, 250, 1, 400, 346):
        r.observe(rows[k:k + size], k)
        k += size
    r.close()
    want = rows[::7][:, [0, 1, 4]]
    for name in ("results.csv", "results.npy"):
        got = read_results(tmp_path / name)
        assert list(got) == ["time", "interval", "c.e_m"]
        assert np.array_equal(np.column_stack(list(got.values())), want), name
    assert r.n_rows == len(want) == 143


def test_the_csv_writer_writes_every_value_bit_for_bit(tmp_path):
    rows = rows_of(5000, 2)
    rows[3, 4], rows[4, 4], rows[5, 4] = 1e-310, -0.0, 1.0     # subnormal, signed zero, integral
    f = CsvFile(tmp_path / "r.csv", COLUMNS)
    for k in range(0, 5000, 999):
        f.write(rows[k:k + 999])
    f.close()
    text = (tmp_path / "r.csv").read_text().splitlines()
    assert text[0] == ",".join(COLUMNS) and len(text) == 5001
    got = np.loadtxt(tmp_path / "r.csv", delimiter=",", skiprows=1)
    assert np.array_equal(got, rows) and math.copysign(1.0, got[4, 4]) == -1.0
    assert text[6].split(",")[4] == "1"                       # %.17g, as results.csv always was


KILLED = textwrap.dedent('''
    import os, sys
    import numpy as np
    from cosim.observers import CsvFile
    f = CsvFile(sys.argv[1], ["a", "b"])
    f.write(np.arange(2000.0).reshape(1000, 2))
    os._exit(9)          # the run dies without closing anything
''')


def test_rows_sent_before_the_run_died_are_on_disk(tmp_path):
    path = tmp_path / "r.csv"
    run = subprocess.run([sys.executable, "-c", KILLED, str(path)], capture_output=True, timeout=60)
    assert run.returncode == 9
    for _ in range(100):                     # the writer finishes on its own, after its run
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2) if path.exists() else np.empty((0, 2))
        if len(data) == 1000:
            break
        subprocess.run(["sleep", "0.1"])
    assert np.array_equal(data, np.arange(2000.0).reshape(1000, 2))


def test_a_dead_writer_is_a_results_error_naming_the_file(tmp_path):
    f = CsvFile(tmp_path / "r.csv", ["a"])
    f._proc.kill()
    f._proc.wait()
    with pytest.raises(ResultsError, match="r.csv: the results writer stopped"):
        for _ in range(100):
            f.write(np.zeros((10000, 1)))
    with pytest.raises(ResultsError, match="no such dir/results.npy: cannot be written"):
        Results(tmp_path / "no such dir", ["a"], formats=("npy",))


def test_the_npy_file_is_readable_while_the_run_goes_on(tmp_path):
    f = NpyFile(tmp_path / "r.npy", ["time", "x"])
    f.write(np.array([[0.0, 1.0], [0.1, 2.0]]))
    mid = np.load(tmp_path / "r.npy")                         # a valid array after every write
    f.write(np.array([[0.2, 3.0]]))
    f.close()
    end = np.load(tmp_path / "r.npy")
    assert mid.shape == (2,) and end.shape == (3,) and list(end["x"]) == [1.0, 2.0, 3.0]
