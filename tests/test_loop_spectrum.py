"""Whole loop at a fixed interval -- plant, internal model, noise estimator, control law --
reproducing the spectral-radius table of DESIGN.md §4 with this project's gains, then checking
that the real controller, run in closed loop, decays or grows at that rate."""

import math

import numpy as np
import pytest

from cosim.analysis import loop_matrix, stability_limit
from emc_fmu import EMCController, EMCParams
from emc_fmu import constants as c
from emc_fmu.discretize import EULER, EXACT

TS = (0.01, 0.03, 0.05, 0.07, 0.10, 0.15, 0.20, 0.30)
TABLE = {  # DESIGN.md §4
    (EULER, c.TAU_M_S): (0.975, 0.930, 0.887, 0.924, 1.169, 1.607, 2.005, 3.846),
    (EXACT, c.TAU_M_S): (0.975, 0.926, 0.880, 0.836, 0.774, 0.681, 0.599, 0.463),
    (EULER, 0.1): (0.979, 0.940, 0.901, 0.861, 0.787, 0.854, 0.966, 1.093),
}


@pytest.mark.parametrize("key", TABLE)
def test_spectral_radius_table_of_the_design_notes(key):
    method, tau = key
    got = [max(abs(np.linalg.eigvals(loop_matrix(ts, method, tau)))) for ts in TS]
    np.testing.assert_allclose(got, TABLE[key], atol=1.5e-3)


def test_model_matching_plant_gives_exactly_the_designed_eigenvalues():
    ts = 0.05
    eig = np.linalg.eigvals(loop_matrix(ts, EXACT, c.TAU_M_S))
    designed = np.exp(np.array([*c.MU_N, *c.MU_K]) * ts)
    np.testing.assert_allclose(np.poly(eig), np.poly(designed), atol=1e-9)


class FirstOrderPlant:
    """The table's plant: tau_m = 36 ms, exact ZOH, speed measured without quantisation."""

    def __init__(self, omega0):
        self.omega = omega0

    def step(self, h, v):
        a = math.exp(-h / c.TAU_M_S)
        self.omega = a * self.omega + (1 - a) * v / c.K_V


def plant_speeds_with_controller(method, tau, ts, n):
    ctrl = EMCController(EMCParams(tau_m_s=tau, discretization=method, supply_v=1e200, ts_initial_s=ts))
    plant = FirstOrderPlant(1.0)
    out = []
    for k in range(n):
        plant.step(ts, ctrl.update(k * ts, plant.omega, 0.0))
        out.append(plant.omega)
    return np.array(out)


def plant_speeds_with_matrix(method, tau, ts, n):
    f = loop_matrix(ts, method, tau)
    z = np.array([1.0, 0.0, 0.0, 0.0, 0.0])
    out = []
    for _ in range(n):
        z = f @ z
        out.append(z[0])
    return np.array(out)


@pytest.mark.parametrize("method, tau, ts", [
    (EULER, c.TAU_M_S, 0.01), (EULER, c.TAU_M_S, 0.05), (EULER, c.TAU_M_S, 0.10),
    (EULER, c.TAU_M_S, 0.15), (EXACT, c.TAU_M_S, 0.15), (EXACT, c.TAU_M_S, 0.30),
    (EULER, 0.1, 0.30),
])
def test_real_controller_is_that_linear_loop(method, tau, ts):
    """The plain controller in closed loop reproduces the loop matrix's trajectory, so the
    table's spectral radii are those of the code that runs in the FMU."""
    n = 80
    got = plant_speeds_with_controller(method, tau, ts, n)
    want = plant_speeds_with_matrix(method, tau, ts, n)
    scale = np.maximum.accumulate(np.maximum(1.0, np.abs(want)))   # envelope
    np.testing.assert_allclose(got / scale, want / scale, atol=1e-9)


def test_euler_diverges_and_exact_converges_at_150_ms():
    euler = plant_speeds_with_controller(EULER, c.TAU_M_S, 0.15, 80)
    exact = plant_speeds_with_controller(EXACT, c.TAU_M_S, 0.15, 80)
    assert abs(euler[-1]) > 1e6
    assert abs(exact[-1]) < 1e-6


def test_stability_limits_bracket_the_table():
    assert 0.07 < stability_limit(EULER, c.TAU_M_S) < 0.10
    assert 0.20 < stability_limit(EULER, 0.1) < 0.30
    assert stability_limit(EXACT, c.TAU_M_S) is None
