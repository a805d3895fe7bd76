"""Differential-drive robot: kinematics against closed-form motions."""

import math

import numpy as np
import pytest

from emc_fmu import DiffDriveRobot, MotorParams, RobotParams
from emc_fmu.errors import InputError, ParameterError, TimingError


def pose(robot):
    return np.array([robot.x, robot.y, robot.theta])


def test_equal_voltages_drive_straight():
    robot = DiffDriveRobot()
    for _ in range(100):
        robot.step(0.02, 6.0, 6.0)
    r = robot.params.wheel_radius_m
    assert robot.y == pytest.approx(0.0, abs=1e-12)
    assert robot.theta == pytest.approx(0.0, abs=1e-12)
    assert robot.x == pytest.approx(r * robot.left.theta, rel=1e-12)
    assert robot.v == pytest.approx(r * robot.omega_left, rel=1e-12)


def test_opposite_voltages_turn_in_place():
    robot = DiffDriveRobot()
    for _ in range(50):
        robot.step(0.02, -5.0, 5.0)
    p = robot.params
    assert math.hypot(robot.x, robot.y) == pytest.approx(0.0, abs=1e-12)
    assert robot.theta == pytest.approx(p.wheel_radius_m * (robot.right.theta - robot.left.theta)
                                        / p.track_m, rel=1e-12)
    assert robot.yaw_rate == pytest.approx(2 * p.wheel_radius_m * robot.omega_right / p.track_m)


def test_steady_wheel_speeds_follow_a_circle():
    robot = DiffDriveRobot()
    robot.step(1.0, 4.0, 8.0)                     # motors settle (tau_m = 36 ms)
    v, w = robot.v, robot.yaw_rate
    radius = v / w
    cx = robot.x - radius * math.sin(robot.theta)
    cy = robot.y + radius * math.cos(robot.theta)
    for _ in range(200):
        robot.step(0.025, 4.0, 8.0)
        assert math.hypot(robot.x - cx, robot.y - cy) == pytest.approx(radius, rel=1e-7)


def test_one_interval_equals_many_small_ones():
    a, b = DiffDriveRobot(), DiffDriveRobot()
    for volts in ((3.0, 9.0), (-4.0, 6.0), (8.0, 8.0)):
        a.step(0.5, *volts)
        for _ in range(25):
            b.step(0.02, *volts)
    np.testing.assert_allclose(pose(a), pose(b), rtol=1e-7, atol=1e-9)
    assert a.omega_left == pytest.approx(b.omega_left, rel=1e-10)


def test_encoders_are_per_side_and_seeded():
    params = RobotParams(left=MotorParams(noise_std_rad_s=0.2, seed=1),
                         right=MotorParams(noise_std_rad_s=0.2, seed=2))
    robot = DiffDriveRobot(params)
    robot.step(0.5, 6.0, 6.0)
    assert robot.omega_left == pytest.approx(robot.omega_right, rel=1e-12)
    assert robot.omega_left_meas != robot.omega_right_meas


def test_per_side_parameters_make_it_veer():
    params = RobotParams(right=MotorParams(k_v=1.2))   # a stronger right motor
    robot = DiffDriveRobot(params)
    robot.step(1.0, 6.0, 6.0)
    assert robot.theta > 0.0 and robot.y > 0.0


def test_reset_returns_to_the_initial_pose():
    robot = DiffDriveRobot(x0=1.0, y0=2.0, theta0=0.5)
    robot.step(0.5, 3.0, 9.0)
    robot.reset()
    assert (robot.x, robot.y, robot.theta, robot.v) == (1.0, 2.0, 0.5, 0.0)


def test_bad_inputs_are_named():
    robot = DiffDriveRobot()
    with pytest.raises(TimingError, match="h = 0.0"):
        robot.step(0.0, 1.0, 1.0)
    with pytest.raises(InputError, match="V_right = nan"):
        robot.step(0.01, 1.0, float("nan"))
    with pytest.raises(ParameterError, match="track = 0.0"):
        RobotParams(track_m=0.0)
    with pytest.raises(ParameterError, match="wheel_radius"):
        RobotParams(wheel_radius_m=-0.03)
