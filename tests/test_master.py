"""The co-simulation master: against the plain closed loop, timing, network, ordering, faults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.master import run_scenario
from cosim.plain import closed_loop
from cosim.recorder import read_results
from cosim.reference import PAPER_PROFILE
from cosim.scenario import load
from cosim.timing import FixedTiming
from emc_fmu import DCMotor, EMCController, PIController

FIXED = ["timing.kind=fixed", "timing.step=0.02"]


def run(tmp_path, name="motor_emc", overrides=(), *, sub="run", fmu_dir=None, **kwargs):
    out = tmp_path / sub
    result = run_scenario(load(name, list(overrides)), out, plots=False, fmu_dir=fmu_dir, **kwargs)
    return result, read_results(out / "results.csv")


@pytest.fixture
def fmu_dir(fmus_dir):
    return fmus_dir


def all_times(res):
    return np.append(res["time"], res["time"][-1] + res["interval"][-1])


def test_fixed_steps_reproduce_the_plain_closed_loop_exactly(tmp_path, fmu_dir):
    result, res = run(tmp_path, overrides=FIXED, fmu_dir=fmu_dir)
    assert result.status == "ok"
    plain = closed_loop(EMCController(), DCMotor(), FixedTiming(0.02).points(10.0), PAPER_PROFILE)
    for col, key in (("ctrl.u", "u"), ("motor.omega_meas", "y"), ("motor.omega", "omega"),
                     ("ctrl.y_bar", "y_bar"), ("ctrl.e_m", "e_m"), ("ctrl.y_m", "y_m")):
        np.testing.assert_array_equal(res[col], plain[key], err_msg=col)
    np.testing.assert_array_equal(res["time"], plain["t"])


@pytest.mark.parametrize("name, controller", [("motor_emc", EMCController), ("motor_pi", PIController)])
def test_irregular_steps_reproduce_the_plain_closed_loop_exactly(tmp_path, fmu_dir, name, controller):
    result, res = run(tmp_path, name, fmu_dir=fmu_dir)
    times = all_times(res)
    assert np.ptp(res["interval"]) > 0.015                  # really irregular
    if controller is EMCController:
        plain = closed_loop(EMCController(), DCMotor(), times, PAPER_PROFILE)
    else:
        from cosim.reference import FirstOrder
        ref = FirstOrder(PAPER_PROFILE, -2.5647)
        plain = closed_loop(PIController(), DCMotor(), times, ref)
    np.testing.assert_array_equal(res["ctrl.u"], plain["u"])
    np.testing.assert_array_equal(res["motor.omega_meas"], plain["y"])


def test_pi_setpoint_is_the_same_trajectory_as_emc_y_bar(tmp_path, fmu_dir):
    _, emc = run(tmp_path, "motor_emc", sub="emc", fmu_dir=fmu_dir)
    _, pi = run(tmp_path, "motor_pi", sub="pi", fmu_dir=fmu_dir)
    np.testing.assert_array_equal(emc["time"], pi["time"])           # same seed, same timing
    np.testing.assert_allclose(pi["ctrl.r"], emc["ctrl.y_bar"], rtol=1e-12, atol=1e-12)


def test_same_seed_same_results_and_another_seed_other_timing(tmp_path, fmu_dir):
    run(tmp_path, sub="a", fmu_dir=fmu_dir)
    run(tmp_path, sub="b", fmu_dir=fmu_dir)
    _, c = run(tmp_path, overrides=["seed=2"], sub="c", fmu_dir=fmu_dir)
    assert (tmp_path / "a/results.csv").read_bytes() == (tmp_path / "b/results.csv").read_bytes()
    a = read_results(tmp_path / "a/results.csv")
    assert len(a["time"]) != len(c["time"]) or not np.array_equal(a["time"], c["time"])


def test_uniform_intervals_stay_within_bounds(tmp_path, fmu_dir):
    _, res = run(tmp_path, overrides=["timing.min=0.01", "timing.max=0.15"], fmu_dir=fmu_dir)
    h = res["interval"][:-1]                                 # the last one is clipped to duration
    assert h.min() >= 0.01 and h.max() <= 0.15
    assert h.mean() == pytest.approx(0.08, rel=0.1)


def test_replay_gives_exactly_the_recorded_communication_points(tmp_path, fmu_dir):
    rng = np.random.default_rng(0)
    stamps = 0.5 + np.cumsum(rng.uniform(0.005, 0.05, 200))
    file = tmp_path / "stamps.csv"
    file.write_text("t\n" + "\n".join(repr(float(x)) for x in stamps) + "\n")
    _, res = run(tmp_path, overrides=["timing.kind=replay", f'timing.file="{file}"', "duration=100"],
                 fmu_dir=fmu_dir)
    np.testing.assert_array_equal(all_times(res), stamps)


def test_jacobi_ordering_delays_the_command_by_one_interval(tmp_path, fmu_dir):
    _, res = run(tmp_path, overrides=FIXED + ["master.ordering=jacobi"], fmu_dir=fmu_dir)
    np.testing.assert_array_equal(res["motor.V"][1:], res["ctrl.u"][:-1])
    _, gs = run(tmp_path, overrides=FIXED, sub="gs", fmu_dir=fmu_dir)
    np.testing.assert_array_equal(gs["motor.V"], gs["ctrl.u"])


def test_bernoulli_loss_rate_and_lost_measurement_semantics(tmp_path, fmu_dir):
    p = 0.3
    result, res = run(tmp_path, overrides=["network.sensor.loss.kind=bernoulli",
                                           f"network.sensor.loss.p={p}", "duration=40"], fmu_dir=fmu_dir)
    lost = res["ctrl.y.lost"] > 0.5
    n = len(lost)
    assert abs(lost.sum() - p * n) < 4 * math.sqrt(n * p * (1 - p))
    assert result.metrics["n_lost"] == result.metrics["n_lost_sensor"] == lost.sum()
    np.testing.assert_array_equal(res["ctrl.y_valid"], (~lost).astype(float))
    k = np.nonzero(lost[1:])[0] + 1
    np.testing.assert_array_equal(res["ctrl.y"][k], res["ctrl.y"][k - 1])        # value held
    ok = np.nonzero(~lost)[0]
    np.testing.assert_array_equal(res["ctrl.y"][ok], res["motor.omega_meas"][ok])
    assert np.all(res["ctrl.e_m"][lost] == 0.0)


def test_gilbert_elliott_loss_is_bursty_at_its_stationary_rate(tmp_path, fmu_dir):
    p_gb, p_bg = 0.02, 0.2
    result, res = run(tmp_path, overrides=["network.sensor.loss.kind=gilbert_elliott",
                                           f"network.sensor.loss.p_gb={p_gb}",
                                           f"network.sensor.loss.p_bg={p_bg}", "duration=200",
                                           "timing.kind=fixed", "timing.step=0.01"], fmu_dir=fmu_dir)
    lost = res["ctrl.y.lost"] > 0.5
    rate = p_gb / (p_gb + p_bg)                  # loss_bad = 1, loss_good = 0
    assert lost.mean() == pytest.approx(rate, rel=0.15)
    edges = np.diff(np.r_[0, lost.astype(int), 0])
    bursts = np.nonzero(edges == -1)[0] - np.nonzero(edges == 1)[0]
    assert bursts.mean() == pytest.approx(1 / p_bg, rel=0.2)           # geometric bursts
    assert result.status == "ok"


def test_lost_command_holds_the_previous_command_at_the_plant(tmp_path, fmu_dir):
    _, res = run(tmp_path, overrides=FIXED + ["network.actuator.loss.kind=bernoulli",
                                              "network.actuator.loss.p=0.4"], fmu_dir=fmu_dir)
    lost = res["motor.V.lost"] > 0.5
    assert 0.3 < lost.mean() < 0.5
    k = np.nonzero(lost[1:])[0] + 1
    np.testing.assert_array_equal(res["motor.V"][k], res["motor.V"][k - 1])
    np.testing.assert_array_equal(res["motor.V"][~lost], res["ctrl.u"][~lost])


def test_losing_the_very_first_packets(tmp_path, fmu_dir):
    """Before any delivery the controller's input holds its start value (a float, not the
    XML's string)."""
    result, res = run(tmp_path, overrides=["network.sensor.loss.outages=[[0.0, 0.5]]"], fmu_dir=fmu_dir)
    assert result.status == "ok", result.error
    early = res["time"] < 0.5
    assert np.all(res["ctrl.y"][early] == 0.0) and np.all(res["ctrl.y_valid"][early] == 0)


def test_outage_window_loses_every_packet_inside_it(tmp_path, fmu_dir):
    result, res = run(tmp_path, overrides=["network.sensor.loss.outages=[[3.0, 5.0]]"], fmu_dir=fmu_dir)
    inside = (res["time"] >= 3.0) & (res["time"] < 5.0)
    np.testing.assert_array_equal(res["ctrl.y.lost"] > 0.5, inside)
    assert result.metrics["n_lost"] == inside.sum()


def test_actuation_delay_inserts_a_plant_communication_point(tmp_path, fmu_dir):
    """A 5 ms delay at 20 ms sampling: the plant runs 5 ms on the old command (encoder not
    read), then 15 ms on the new one -- compared with the plain models stepped so."""
    _, res = run(tmp_path, overrides=FIXED + ["network.actuator.delay.kind=fixed",
                                              "network.actuator.delay.value=0.005"], fmu_dir=fmu_dir)
    ctrl, motor = EMCController(), DCMotor()
    held, omega, u_out = 0.0, [], []
    for k, t in enumerate(res["time"]):
        u = ctrl.update(t, motor.omega_meas, PAPER_PROFILE(t))
        omega.append(motor.omega)
        u_out.append(u)
        motor.step(0.005, held, sample=False)
        motor.step(0.015 if k < len(res["time"]) - 1 else res["interval"][-1] - 0.005, u)
        held = u
    np.testing.assert_allclose(res["motor.omega"], omega, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res["ctrl.u"], u_out, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(res["motor.V"][1:], res["ctrl.u"][:-1])      # held at t_k
    assert np.all(res["motor.V.delay"] == 0.005)


def test_delays_longer_than_the_interval_arrive_intervals_later(tmp_path, fmu_dir):
    result, res = run(tmp_path, overrides=FIXED + ["network.actuator.delay.kind=fixed",
                                                   "network.actuator.delay.value=0.03"], fmu_dir=fmu_dir)
    assert result.status == "ok"
    np.testing.assert_array_equal(res["motor.V"][2:], res["ctrl.u"][:-2])


def test_random_delays_never_apply_an_older_command_after_a_newer(tmp_path, fmu_dir):
    result, res = run(tmp_path, overrides=FIXED + ["network.actuator.delay.kind=uniform",
                                                   "network.actuator.delay.min=0.0",
                                                   "network.actuator.delay.max=0.06"], fmu_dir=fmu_dir)
    assert result.status == "ok"
    d = res["motor.V.delay"]
    assert d.min() >= 0 and d.max() <= 0.06 and d.std() > 0.01
    # the command held at t_k is the newest one that has arrived by then
    t, u = res["time"], res["ctrl.u"]
    for k in range(5, len(t)):
        arrived = np.nonzero(t[:k + 1] + d[:k + 1] <= t[k] + 1e-9)[0]
        assert res["motor.V"][k] == u[arrived.max()]


def test_a_plant_that_fails_stops_the_run_with_everything_before_on_disk(tmp_path, fmu_dir, faulty_fmu):
    scenario = tmp_path / "faulty.toml"
    text = (load("motor_emc").file.read_text()
            .replace('fmu = "DCMotor"', f'fmu = "{faulty_fmu}"')
            .replace('substep_flag = "sample"\n', "")
            .replace("noise_std = 0.0", "fail_at = 2.5\nmode = 1")
            .replace('"motor.omega", "motor.current"', ""))
    scenario.write_text(text)
    result = run_scenario(load(scenario), tmp_path / "out", plots=False, fmu_dir=fmu_dir)
    assert result.status == "failed"
    assert "FMU 'motor'" in result.error and "fmi2DoStep" in result.error
    assert "fmi2Discard" in result.error and "injected failure" in result.error
    assert result.metrics["stopped_at_s"] == pytest.approx(2.5, abs=0.03)
    res = read_results(tmp_path / "out/results.csv")
    assert res["time"][-1] < 2.5 <= res["time"][-1] + 0.031
    assert len(res["time"]) > 80


def test_robot_with_two_emc_instances_follows_the_kinematics(tmp_path, fmu_dir):
    result, res = run(tmp_path, "robot_emc", fmu_dir=fmu_dir)
    assert result.status == "ok"
    t = res["time"]
    straight = t < 3.0
    # identical wheels, identical controllers: a straight line, exactly
    assert np.max(np.abs(res["robot.y"][straight])) < 1e-12
    assert np.max(np.abs(res["robot.theta"][straight])) < 1e-12
    assert res["robot.x"][np.searchsorted(t, 2.9)] == pytest.approx(0.2 * (2.9 - 0.39), rel=0.03)
    # the turn: 0.785398 rad/s for 2 s -> a quarter turn, then straight again
    end = t > 7.5
    assert np.mean(res["robot.theta"][end]) == pytest.approx(math.pi / 2, rel=0.02)
    assert np.max(np.abs(res["robot.yaw_rate"][end])) < 0.05
    # the pose integrates v and yaw rate (unicycle), checked independently on the samples
    h = res["interval"]
    theta = np.concatenate([[0.0], np.cumsum(res["robot.yaw_rate"] * h)])[:-1]
    x = np.cumsum(res["robot.v"] * np.cos(theta) * h)
    y = np.cumsum(res["robot.v"] * np.sin(theta) * h)
    assert x[-1] == pytest.approx(res["robot.x"][-1], abs=0.02)
    assert y[-1] == pytest.approx(res["robot.y"][-1], abs=0.02)
