"""The FMU interfaces: value references pinned, units defined, starts = plain-model defaults."""

import pytest

from emc_fmu import DCMotor, EMCParams, MotorParams, PIParams, RobotParams
from emc_fmu.fmi.interface import INTERFACES, OUTPUT, PARAMETER, UNITS

PINNED = {
    "EMCController": {"y": 0, "r": 1, "y_valid": 2, "u": 3, "u_bar": 4, "u_trk": 5, "u_d": 6,
                      "y_m": 7, "e_m": 8, "y_bar": 9, "x_d1": 10, "x_d2": 11, "interval": 12,
                      "saturated": 13, "n_lost": 14, "tau_m": 15, "k_v": 16, "supply_v": 17,
                      "mu_R": 18, "mu_K1": 19, "mu_K2": 20, "mu_N1": 21, "mu_N2": 22, "mu_N3": 23,
                      "exact_discretization": 24, "disturbance_rejection": 25, "ts_initial": 26},
    "PIController": {"y": 0, "r": 1, "y_valid": 2, "u": 3, "u_trk": 4, "u_p": 5, "u_i": 6, "e": 7,
                     "n_lost": 8, "Kp": 9, "Ki": 10, "supply_v": 11},
    "DCMotor": {"V": 0, "load_torque": 1, "sample": 2, "omega": 3, "omega_meas": 4, "theta": 5,
                "current": 6, "voltage": 7, "counts": 8, "tau_m": 9, "tau_a": 10, "k_v": 11,
                "inertia": 12, "supply_v": 13, "coulomb_friction": 14, "counts_per_rev": 15,
                "noise_std": 16, "seed": 17, "omega0": 18, "theta0": 19},
    "DiffDriveRobot": {
        "V_left": 0, "V_right": 1, "load_left": 2, "load_right": 3, "sample": 4, "omega_left": 5,
        "omega_right": 6, "omega_left_meas": 7, "omega_right_meas": 8, "x": 9, "y": 10,
        "theta": 11, "v": 12, "yaw_rate": 13, "wheel_radius": 14, "track": 15, "substep": 16,
        "x0": 17, "y0": 18, "theta0": 19, "left.tau_m": 20, "left.tau_a": 21, "left.k_v": 22,
        "left.inertia": 23, "left.supply_v": 24, "left.coulomb_friction": 25,
        "left.counts_per_rev": 26, "left.noise_std": 27, "left.seed": 28, "right.tau_m": 29,
        "right.tau_a": 30, "right.k_v": 31, "right.inertia": 32, "right.supply_v": 33,
        "right.coulomb_friction": 34, "right.counts_per_rev": 35, "right.noise_std": 36,
        "right.seed": 37},
}


@pytest.mark.parametrize("name", INTERFACES)
def test_value_references_are_pinned(name):
    assert {v.name: i for i, v in enumerate(INTERFACES[name])} == PINNED[name]


@pytest.mark.parametrize("name", INTERFACES)
def test_every_unit_is_defined_and_every_output_is_calculated(name):
    for v in INTERFACES[name]:
        assert v.unit is None or v.unit in UNITS, v.name
        assert (v.start is None) == (v.causality == OUTPUT), v.name
        assert v.description


def test_issue_names_are_present():
    names = {k: {v.name for v in t} for k, t in INTERFACES.items()}
    assert {"y", "r", "y_valid", "u", "u_trk", "u_d", "y_m", "e_m", "y_bar", "x_d1", "x_d2",
            "tau_m", "k_v", "supply_v", "mu_R", "mu_K1", "mu_K2", "mu_N1", "mu_N2", "mu_N3",
            "exact_discretization", "disturbance_rejection"} <= names["EMCController"]
    assert {"y", "r", "y_valid", "u", "u_trk", "Kp", "Ki", "supply_v"} <= names["PIController"]
    assert {"V", "load_torque", "omega", "omega_meas", "theta", "tau_m", "tau_a", "k_v",
            "supply_v", "counts_per_rev", "noise_std", "seed"} <= names["DCMotor"]
    assert {"V_left", "V_right", "omega_left", "omega_right", "omega_left_meas",
            "omega_right_meas", "x", "y", "theta", "v", "yaw_rate"} <= names["DiffDriveRobot"]


def _param_starts(name):
    return {v.name: v.start for v in INTERFACES[name] if v.causality == PARAMETER}


def test_parameter_starts_are_the_plain_model_defaults():
    emc, e = _param_starts("EMCController"), EMCParams()
    assert (emc["tau_m"], emc["k_v"], emc["supply_v"], emc["mu_R"]) == (e.tau_m_s, e.k_v, e.supply_v, e.mu_r)
    assert (emc["mu_K1"], emc["mu_K2"]) == e.mu_k
    assert (emc["mu_N1"], emc["mu_N2"], emc["mu_N3"]) == e.mu_n
    assert emc["exact_discretization"] is (e.discretization == "exact")
    pi, p = _param_starts("PIController"), PIParams()
    assert (pi["Kp"], pi["Ki"], pi["supply_v"]) == (p.kp, p.ki, p.supply_v)
    motor, m = _param_starts("DCMotor"), MotorParams()
    assert (motor["tau_m"], motor["tau_a"], motor["k_v"], motor["inertia"], motor["counts_per_rev"]) \
        == (m.tau_m_s, m.tau_a_s, m.k_v, m.inertia_kgm2, m.counts_per_rev)
    robot, r = _param_starts("DiffDriveRobot"), RobotParams()
    assert (robot["wheel_radius"], robot["track"], robot["left.seed"], robot["right.seed"]) \
        == (r.wheel_radius_m, r.track_m, r.left.seed, r.right.seed)
    assert DCMotor().params == m
