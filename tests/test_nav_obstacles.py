"""Obstacle stop geometry, the obstacle layer's marking and clearing, recovery's bounded sequence, the footprint radius."""

import math

import numpy as np
import pytest

from nav.obstacles import ObstacleConfig, free_distance, raytrace_scan, stoppable_speed, stopping_distance
from slam.preprocess import scan_to_points
from nav.recovery import Recovery, RecoveryConfig
from spider.robot.description import load_description
from spider.navigation.navigator import NavConfig
from spider.robot.footprint import footprint_radius_m


def test_free_distance_of_a_circle_moving_towards_points():
    pts = np.array([[1.0, 0.0], [1.0, 0.5], [-1.0, 0.0]])
    assert free_distance(pts, np.array([1.0, 0.0]), 0.3) == pytest.approx(0.7)  # straight at it
    assert free_distance(pts, np.array([0.0, 1.0]), 0.3) == math.inf  # sideways: nothing in the band
    # the point at lateral 0.2 is touched earlier than its along-track distance
    p = np.array([[1.0, 0.2]])
    assert free_distance(p, np.array([1.0, 0.0]), 0.3) == pytest.approx(1.0 - math.sqrt(0.09 - 0.04))
    assert free_distance(np.array([[0.1, 0.1]]), np.array([1.0, 0.0]), 0.3) == 0.0  # already touching
    assert free_distance(pts, np.array([0.0, 0.0]), 0.3) == math.inf  # not moving


def test_stopping_distance_grows_with_speed():
    cfg = ObstacleConfig(latency_s=0.2, max_decel_mps2=0.5, stop_margin_m=0.05)
    assert stopping_distance(0.0, cfg) == pytest.approx(0.05)
    assert stopping_distance(0.25, cfg) == pytest.approx(0.25 * 0.2 + 0.0625 + 0.05)


def test_stoppable_speed_brakes_within_the_free_distance_less_the_margin():
    cfg = ObstacleConfig()
    assert stoppable_speed(cfg.stop_margin_m, cfg) == 0.0 and stoppable_speed(0.0, cfg) == 0.0
    v = stoppable_speed(0.3, cfg)  # braking from v at max_decel covers exactly the free distance less the margin
    assert v * v / (2.0 * cfg.max_decel_mps2) == pytest.approx(0.3 - cfg.stop_margin_m)


def test_scan_points_drop_invalid_and_near_returns():
    """The navigator's obstacle points are slam.preprocess's (one scan -> points for the whole stack)."""
    a = np.array([0.0, np.pi / 2, np.pi, 0.1])
    r = np.array([1.0, np.nan, 0.1, 2.0])
    pts = scan_to_points(a, r, min_range_m=0.15, max_range_m=np.inf)
    np.testing.assert_allclose(pts, [[1.0, 0.0], [2.0 * np.cos(0.1), 2.0 * np.sin(0.1)]])


def test_obstacle_layer_marks_hits_and_clears_along_rays():
    cfg = ObstacleConfig(obstacle_range_m=2.5, raytrace_range_m=3.0, clear_gap_m=0.1)
    mark = np.zeros((100, 100), bool)
    angles = np.linspace(-0.2, 0.2, 41)
    pose = np.array([1.0, 2.5, 0.0])
    box = raytrace_scan(mark, pose, angles, np.full(41, 1.5), np.zeros(2), 0.05, cfg)  # a wall 1.5 m ahead
    cell = (int(2.5 / 0.05), int(2.5 / 0.05))
    assert box[cell]
    assert not mark.any()  # the input is not changed
    far = raytrace_scan(box, pose, angles, np.full(41, 2.8), np.zeros(2), 0.05, cfg)  # the wall moved away: beyond range
    assert not far[cell] and not far.any()
    gone = raytrace_scan(box, pose, angles, np.full(41, np.nan), np.zeros(2), 0.05, cfg)  # no returns: cleared
    assert not gone.any()


def test_recovery_runs_the_sequence_then_gives_up():
    rec = Recovery(RecoveryConfig(max_rounds=2))
    names = []
    while (b := rec.next(back_direction=(0.0, -1.0))) is not None:
        names.append(b.name)
        if b.name == "back_off":
            assert b.twist[1] < 0 and b.twist[0] == 0.0 and b.duration_s > 0
    assert names == ["replan", "wait", "back_off", "rotate"] * 2
    assert rec.exhausted
    rec.reset()
    assert rec.next().name == "replan"


def test_footprint_radius_from_the_description_and_config():
    desc = load_description()
    r = footprint_radius_m(desc)
    feet = desc.mount_m[:, :2] + desc.stance_foot_radius_m * np.stack([np.cos(desc.yaw_rad), np.sin(desc.yaw_rad)], axis=1)
    assert r == pytest.approx(np.hypot(*feet.T).max() + desc.foot_radius_m)
    assert 0.2 < r < 0.4
    cfg = NavConfig.for_robot(desc, margin_m=0.03)
    assert cfg.costmap.robot_radius_m == pytest.approx(r + 0.03) == cfg.obstacles.robot_radius_m
    assert cfg.costmap.inflation_radius_m >= cfg.costmap.robot_radius_m + 0.3


def test_goal_argument_and_the_task_source():
    from spider.runtime.vocabulary import Explore, Goal
    from spider.errors import ConfigError
    from spider.navigation.navigator import Navigator, NavTask, parse_goal_arg

    assert parse_goal_arg("1.5,-2") == Goal(1.5, -2.0, None)
    assert parse_goal_arg(" 1, 2, 1.57 ") == Goal(1.0, 2.0, 1.57)
    for bad in ("1", "a,b", "1,2,3,4", "1,nan"):
        with pytest.raises(ConfigError, match="--goal must be X,Y"):
            parse_goal_arg(bad)
    nav = Navigator()
    task = NavTask(nav, Explore())
    assert not task.done and task.events() == [Explore()] and task.events() == []
    nav.handle(Explore())
    assert nav.active and not task.done
    from spider.runtime.vocabulary import CancelGoal

    nav.handle(CancelGoal())
    assert task.done
