"""The command line."""

import re

from cosim.cli import main


def test_demo_prints_a_summary_with_measured_numbers(capsys):
    assert main(["demo", "--duration", "3", "--seed", "2"]) == 0
    out = capsys.readouterr().out
    rmse = float(re.search(r"RMSE\(y_bar - y\) = ([0-9.]+)", out).group(1))
    assert 0.0 < rmse < 1.0
    assert re.search(r"seed 2: \d+ steps in 3 s", out)


def test_demo_exact_discretisation(capsys):
    assert main(["demo", "--duration", "2", "--discretization", "exact", "--tmax", "0.15"]) == 0
    out = capsys.readouterr().out
    assert "exact discretisation" in out
    assert "nan" not in out.lower()


def test_bad_timing_is_an_error_naming_the_value(capsys):
    assert main(["demo", "--tmin", "0.05", "--tmax", "0.01"]) == 2
    err = capsys.readouterr().err
    assert "timing.max = 0.01" in err and "timing.min = 0.05" in err
