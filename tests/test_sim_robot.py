"""The MuJoCo backend behaves like the servo-driven robot it twins (spider_sim/robot.py)."""

from dataclasses import replace

import numpy as np
import pytest

from spider.robot.description import load_description, neutral_joints
from spider.errors import JointTargetError
from spider.robot.hal import Robot
from spider_sim.robot import SimRobot
from spider_sim.worlds.world import load_world

DESC = load_description()
NOMINAL_M = DESC.stance_body_height_m
Q0 = neutral_joints(DESC)


def standing(robot: SimRobot, settle_s: float = 2.0) -> SimRobot:
    robot.set_servo_power(True)
    robot.command_joints(Q0)
    robot.sleep_until(robot.now() + settle_s)
    return robot


def test_sim_robot_implements_the_robot_contract():
    assert isinstance(SimRobot(world=None, lidar=False), Robot)


def test_spawns_at_the_world_spawn_pose_in_the_neutral_pose_with_power_off():
    robot = SimRobot(world="office", lidar=False)
    x, y, yaw = load_world("office").spawn
    np.testing.assert_allclose(robot.true_pose(), (x, y, yaw), atol=1e-9)
    assert robot.body_height() == pytest.approx(NOMINAL_M, abs=1e-9)
    np.testing.assert_allclose(robot.joint_positions(), Q0, atol=1e-12)
    assert robot.now() == 0.0 and not robot.servo_power


def test_stands_within_5_mm_of_nominal_height_with_30_percent_torque_margin():
    robot = standing(SimRobot(world="office", lidar=False))
    heights, peak, contacts = [], 0.0, True
    end = robot.now() + 10.0
    while robot.now() < end - 1e-9:
        robot.sleep_until(robot.now() + robot.dt)  # every physics step: the true peak torque
        heights.append(robot.body_height())
        peak = max(peak, float(np.abs(robot.actuator_torques()).max()))
        contacts &= bool(robot.foot_contacts().all())
    err = np.abs(np.array(heights) - NOMINAL_M).max()
    assert err <= 0.005, f"body height off nominal by {err * 1000:.1f} mm"
    assert peak <= 0.7 * DESC.servo.stall_torque_nm, f"peak servo torque {peak:.3f} N m"
    assert contacts, "all eight feet stay on the floor"


def test_servos_at_ten_percent_of_stall_torque_cannot_hold_the_body_up():
    weak = replace(DESC, servo=replace(DESC.servo, stall_torque_nm=0.1 * DESC.servo.stall_torque_nm))
    robot = standing(SimRobot(world=None, lidar=False, description=weak), settle_s=3.0)
    assert NOMINAL_M - robot.body_height() > 0.02


def test_a_90_degree_step_takes_at_least_the_datasheet_time():
    robot = SimRobot(world=None, lidar=False)
    lifted = Q0.copy()
    lifted[0] = [0.0, np.deg2rad(60), np.deg2rad(-105)]  # L1 in the air: no floor to slow the tibia
    standing(robot).command_joints(lifted)
    robot.sleep_until(robot.now() + 1.0)
    start = robot.joint_positions()[0, 2]
    step = lifted.copy()
    step[0, 2] = np.deg2rad(-15)
    robot.command_joints(step)  # at a 20 ms boundary: takes effect now
    t0, covered = robot.now(), np.deg2rad(89)
    while robot.joint_positions()[0, 2] - start < covered and robot.now() - t0 < 2.0:
        robot.sleep_until(robot.now() + robot.dt)
    took = robot.now() - t0
    datasheet = covered / DESC.servo.no_load_speed_rad_s  # 0.16 s / 60 deg
    assert datasheet <= took < 2 * datasheet, f"89 deg took {took:.3f} s, datasheet {datasheet:.3f} s"


def test_power_off_makes_the_spider_collapse():
    robot = standing(SimRobot(world=None, lidar=False), settle_s=1.0)
    robot.set_servo_power(False)
    robot.sleep_until(robot.now() + 1.0)
    assert robot.body_height() < NOMINAL_M - 0.05
    assert np.all(robot.actuator_torques() == 0.0)


def test_nothing_holds_the_body_before_the_loop_powers_the_servos_on():
    robot = SimRobot(world=None, lidar=False)
    robot.sleep_until(1.0)
    assert robot.body_height() < NOMINAL_M - 0.05


def test_nan_command_raises_and_the_previous_targets_stay():
    robot = standing(SimRobot(world=None, lidar=False), settle_s=0.1)
    before = robot.servo_targets().copy()
    bad = Q0.copy()
    bad[3, 1] = np.nan
    with pytest.raises(JointTargetError):
        robot.command_joints(bad)
    robot.sleep_until(robot.now() + 0.1)
    np.testing.assert_array_equal(robot.servo_targets(), before)


def test_commands_take_effect_at_the_next_50_hz_period_as_quantised_pulses():
    robot = SimRobot(world=None, lidar=False)
    robot.set_servo_power(True)
    before = robot.servo_targets().copy()
    q = Q0 + np.deg2rad(3.3)
    robot.sleep_until(0.005)
    robot.command_joints(q)
    robot.sleep_until(0.018)
    np.testing.assert_array_equal(robot.servo_targets(), before)
    robot.sleep_until(0.022)
    expected = robot.servo.ticks_to_joints(robot.servo.joints_to_ticks(q))
    np.testing.assert_array_equal(robot.servo_targets(), expected)
    step_rad = robot.servo.tick_resolution_rad()
    assert np.all(np.abs(expected - q) <= step_rad / 2 + 1e-12) and np.any(expected != q)


def _run(seed: int) -> tuple[np.ndarray, list]:
    robot = SimRobot(world="office", seed=seed, lidar=True)
    robot.set_servo_power(True)
    poses, scans = [], []
    for k in range(1, 76):  # 1.5 s of a wiggling 50 Hz loop
        q = Q0 + 0.2 * np.sin(0.2 * k + np.arange(24).reshape(8, 3))
        robot.command_joints(q)
        robot.sleep_until(k * 0.02)
        poses.append(robot.data.qpos.copy())
        scans += robot.scans()
    return np.array(poses), scans


def test_the_same_seed_gives_the_identical_trajectory_and_scans():
    (poses_a, scans_a), (poses_b, scans_b) = _run(3), _run(3)
    np.testing.assert_array_equal(poses_a, poses_b)
    assert len(scans_a) == len(scans_b) >= 7  # 5.5 Hz for 1.5 s
    for a, b in zip(scans_a, scans_b):
        assert a.stamp == b.stamp
        np.testing.assert_array_equal(a.ranges, b.ranges)
    _, scans_c = _run(4)
    assert not np.array_equal(scans_a[0].ranges, scans_c[0].ranges, equal_nan=True)  # the seed drives the noise


def test_reset_returns_to_the_spawn_state():
    robot = standing(SimRobot(world=None, lidar=False), settle_s=0.5)
    robot.reset(seed=1)
    assert robot.now() == 0.0 and not robot.servo_power
    np.testing.assert_allclose(robot.joint_positions(), Q0, atol=1e-12)
    assert robot.body_height() == pytest.approx(NOMINAL_M, abs=1e-12)
