"""Lidar mode (scan rate and sector) through the robot contract: the shared sector cut and the sim backend."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gait import commands as cmd
import se2
from spider.robot.description import neutral_joints
from spider.errors import ConfigError
from spider.robot.hal import LidarModeControl, LidarScan
from spider.robot.lidar_mode import check_rate, check_sector, cut_sector, in_sector
from spider_sim.robot import SimRobot
from tests.walk_helpers import DT, make_engine, stand_up


def synthetic_scan(n: int = 360) -> LidarScan:
    """A full turn sampled as the sim does: angles ascending, offsets running backwards with angle."""
    angles = (np.arange(n) + 0.25) * 2 * math.pi / n
    offsets = (n - 1 - np.arange(n)) / (n * 5.5)
    return LidarScan(stamp=10.0, angles=angles, ranges=np.linspace(0.5, 3.0, n), offsets=offsets,
                     quality=np.full(n, 40, dtype=np.uint8))


def test_a_sector_keeps_only_the_samples_inside_it_in_ascending_order_also_through_pi_and_zero():
    scan = synthetic_scan()
    front = cut_sector(scan, (-math.pi / 2, math.pi / 2))  # wraps through 0: [3 pi/2, 2 pi) and [0, pi/2]
    assert len(front.angles) == 180 and np.all(np.diff(front.angles) > 0)
    assert np.all((front.angles <= math.pi / 2) | (front.angles >= 3 * math.pi / 2))
    rear = cut_sector(scan, (2.5, -2.5))  # wraps through +-pi: the 77 deg behind the sensor
    assert np.all((rear.angles >= 2.5) & (rear.angles <= 2 * math.pi - 2.5))
    assert len(rear.angles) == np.sum((scan.angles >= 2.5) & (scan.angles <= 2 * math.pi - 2.5)) > 60
    for cut in (front, rear):  # every kept sample keeps its range, quality and absolute time
        idx = np.searchsorted(scan.angles, cut.angles)
        np.testing.assert_array_equal(cut.ranges, scan.ranges[idx])
        np.testing.assert_allclose(cut.stamp + cut.offsets, scan.stamp + scan.offsets[idx], atol=1e-12)
        assert cut.offsets.min() == 0.0  # the stamp is the first kept sample's time
    assert cut_sector(scan, None) is scan
    assert in_sector(np.array([0.0, math.pi, -math.pi]), check_sector((3.0, -3.0))).tolist() == [False, True, True]


@pytest.mark.parametrize("sector", [(0.0, float("nan")), (1.0, 1.0), (0.0, 0.01), ("a", 1.0), (1.0,)])
def test_a_sector_that_is_not_finite_empty_or_too_narrow_is_refused(sector):
    with pytest.raises(ConfigError, match="lidar sector"):
        check_sector(sector)


def test_a_rate_outside_the_motor_range_is_refused_with_the_range():
    assert check_rate(7, (2.0, 10.0)) == 7.0
    for bad in (1.9, 10.5, float("inf"), float("nan"), None):
        with pytest.raises(ConfigError, match="2-10 Hz|number"):
            check_rate(bad, (2.0, 10.0))


def stand_and_scan(robot: SimRobot, seconds: float) -> list[LidarScan]:
    t0 = robot.now()
    for k in range(1, round(seconds / DT) + 1):
        robot.sleep_until(t0 + k * DT)
    return robot.scans()


def standing_sim(seed: int = 3) -> SimRobot:
    robot = SimRobot(world="room", seed=seed, lidar=True)
    robot.command_joints(neutral_joints(robot.description))
    robot.set_servo_power(True)
    return robot


def test_a_faster_motor_gives_fewer_samples_per_revolution_at_the_fixed_sample_rate():
    robot = standing_sim()
    assert isinstance(robot, LidarModeControl)
    default = stand_and_scan(robot, 0.8)
    assert robot.lidar_mode().rate_hz == 5.5 and {len(s.angles) for s in default} == {360}
    info = robot.set_lidar_mode(10.0, None)
    assert (info.rate_hz, info.samples_per_rev, info.adjustable) == (10.0, 198, True)  # 1980 samples/s
    fast = stand_and_scan(robot, 0.8)
    assert len(fast) >= 6 and {len(s.angles) for s in fast} == {198}
    np.testing.assert_allclose(np.diff([s.stamp for s in fast]), 0.1, atol=1e-9)  # one turn per 0.1 s
    assert all(0.094 <= s.offsets.max() <= 0.1 + 1e-9 for s in fast)  # cast at 2 ms physics steps
    robot.set_lidar_mode(2.0, None)
    slow = stand_and_scan(robot, 1.5)
    assert len(slow) >= 2 and {len(s.angles) for s in slow} == {990}
    with pytest.raises(ConfigError, match="2-10 Hz"):
        robot.set_lidar_mode(12.0, (0.0, 1.0))
    assert robot.lidar_mode().rate_hz == 2.0 and robot.lidar_mode().sector is None  # nothing changed


def test_the_default_mode_set_explicitly_leaves_the_scans_bit_for_bit_unchanged():
    plain, explicit = standing_sim(), standing_sim()
    explicit.set_lidar_mode(5.5, None)
    explicit.set_lidar_mode(None, None)
    a, b = stand_and_scan(plain, 0.8), stand_and_scan(explicit, 0.8)
    assert len(a) == len(b) >= 4
    for x, y in zip(a, b):
        assert x.stamp == y.stamp and np.array_equal(x.angles, y.angles) and np.array_equal(x.offsets, y.offsets)
        np.testing.assert_array_equal(x.ranges, y.ranges)


def test_a_sector_scan_of_the_sim_holds_only_that_sector_and_the_same_ranges_as_the_full_scan():
    full, cut = standing_sim(), standing_sim()
    cut.set_lidar_mode(None, (-math.pi / 2, math.pi / 2))
    a, b = stand_and_scan(full, 0.8), stand_and_scan(cut, 0.8)
    assert len(a) == len(b) >= 4
    for x, y in zip(a, b):
        assert len(y.angles) == 180 and np.all((y.angles <= math.pi / 2) | (y.angles >= 3 * math.pi / 2))
        keep = in_sector(x.angles, (-math.pi / 2, math.pi / 2))
        np.testing.assert_array_equal(y.ranges, x.ranges[keep])
        np.testing.assert_allclose(y.stamp + y.offsets, x.stamp + x.offsets[keep], atol=1e-12)


def walk_with_slam(sector, seconds: float = 18.0, seed: int = 0) -> dict:
    """The room world's built-in route (room_loop: a 0.9 m circle at 0.15 m/s) with the lidar in
    ``sector``; SLAM (the engine the run uses) fed every scan with the gait odometry at its stamp.
    Returns the ATE [m] against ground truth and the scan sizes."""
    import slam
    from slam.evaluation import absolute_trajectory_error

    robot = SimRobot(world="room", seed=seed, lidar=True)
    robot.set_lidar_mode(None, sector)
    engine = make_engine(robot)
    spawn = np.asarray(robot.world.spawn, dtype=float)
    stand_up(robot, engine)
    robot.scans()  # standing up in place: SLAM starts with the walk
    mapper = slam.SlamEngine(slam.SlamConfig.for_lidar_360(), initial_pose=spawn.copy())
    ticks_t, ticks_odom, truth_t, truth = [], [], [], []
    est_t, est, sizes = [], [], []
    t0 = robot.now()
    for k in range(round(seconds / DT)):
        command = cmd.Walk(0.15, 0.0, 0.1667) if k == 0 else None
        robot.command_joints(engine.step(command, DT))
        robot.sleep_until(t0 + (k + 1) * DT)
        ticks_t.append(robot.now())
        ticks_odom.append(se2.compose(spawn, engine.odometry()[0]))
        truth_t.append(robot.now())
        truth.append(robot.true_pose())
        for scan in robot.scans():
            odom = np.array(ticks_odom)
            yaw = np.unwrap(odom[:, 2])
            at = [np.interp(scan.stamp, ticks_t, odom[:, i]) for i in range(2)] + [np.interp(scan.stamp, ticks_t, yaw)]
            res = mapper.add_scan(scan, odom_pose=np.array(at))
            est_t.append(res.stamp)
            est.append(res.pose)
            sizes.append(len(scan.angles))
    ate = absolute_trajectory_error(np.array(est_t), np.array(est), np.array(truth_t), np.array(truth))
    walked = float(np.sum(np.linalg.norm(np.diff(np.array(truth)[:, :2], axis=0), axis=1)))
    return {"ate_m": ate, "sizes": sizes, "walked_m": walked}


def test_slam_keeps_tracking_on_a_180_degree_sector_scan():
    out = walk_with_slam((-math.pi / 2, math.pi / 2))
    assert out["walked_m"] > 1.8  # the route was walked: about 2.7 m in 18 s at 0.15 m/s
    assert len(out["sizes"]) >= 90 and max(out["sizes"]) <= 181  # only the front half reached SLAM
    assert out["ate_m"]["rmse"] <= 0.05
