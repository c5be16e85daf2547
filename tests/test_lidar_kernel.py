"""The C-speed stepping of the sweeping lidar matches the bindings path exactly (spider_sim/lidar_kernel.py)."""

from __future__ import annotations

import numpy as np

from spider.robot.description import neutral_joints
from spider_sim.lidar_kernel import mujoco_functions
from spider_sim.robot import SimRobot


def stand_and_scan(c_speed: bool, seconds: float = 0.8) -> tuple[SimRobot, list]:
    robot = SimRobot(world="office", seed=5, lidar=True)
    if not c_speed:
        robot._lidar._c_functions = None  # the bindings path: mj_step, then cast() with mj_ray
    robot.set_servo_power(True)
    robot.command_joints(neutral_joints(robot.description))
    for k in range(1, round(seconds / 0.02) + 1):  # a 50 Hz loop, as the mission loop runs it
        robot.sleep_until(k * 0.02)
    return robot, robot.scans()


def test_the_bindings_libmujoco_is_reachable_so_the_c_speed_path_is_used() -> None:
    assert mujoco_functions() is not None
    assert SimRobot(world="office", lidar=True)._lidar._c_functions is not None


def test_c_speed_stepping_gives_the_same_trajectory_and_scans_as_the_bindings() -> None:
    fast, fast_scans = stand_and_scan(True)
    slow, slow_scans = stand_and_scan(False)
    assert fast.now() == slow.now() and np.array_equal(fast.data.qpos, slow.data.qpos)
    assert len(fast_scans) == len(slow_scans) >= 4
    for a, b in zip(fast_scans, slow_scans):
        assert a.stamp == b.stamp and np.array_equal(a.offsets, b.offsets) and np.array_equal(a.angles, b.angles)
        assert np.array_equal(a.quality, b.quality)
        np.testing.assert_allclose(a.ranges, b.ranges, atol=1e-9)  # NaN where the other is NaN


def test_every_sample_is_cast_at_its_own_step_time() -> None:
    robot, scans = stand_and_scan(True)
    dt, spec = robot.dt, robot.description.lidar
    for scan in scans:
        cast_t = scan.stamp + scan.offsets  # (N,) the step start times the samples were cast at
        assert np.allclose(cast_t / dt, np.round(cast_t / dt), atol=1e-6)
        steps = len(np.unique(np.round(cast_t / dt)))  # one cast per physics step of the revolution
        assert abs(steps - 1 / (spec.rate_hz * dt)) <= 2
