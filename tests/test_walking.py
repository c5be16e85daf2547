"""The gait engine walking the MuJoCo twin (room world, no lidar): speed, heading, patterns, stop, one leg, power."""

from __future__ import annotations

import numpy as np
import pytest

from gait import commands as cmd
from tests.walk_helpers import DT, FALL_HEIGHT_M, make_sim, run, stand_up, wrap

SETTLE_S = 2.0  # start-up transient left out of speed averages [s]


def _feet_in_body(robot) -> np.ndarray:
    """The sim's foot sites (8, 3) in its body frame [m]."""
    pos, (w, x, y, z) = robot.true_pose_3d()
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return (robot.foot_sites() - pos) @ rot


def _mean_velocity(trace, start_s: float = SETTLE_S) -> tuple[np.ndarray, float]:
    """Mean world velocity expressed in the start heading (vx, vy) and mean yaw rate over the trace tail."""
    a = trace.arrays()
    k = int(round(start_s / DT))
    t, p = a["t"], a["pose"]
    dt = t[-1] - t[k]
    yaw0 = p[0, 2]
    d = p[-1, :2] - p[k, :2]
    c, s = np.cos(yaw0), np.sin(yaw0)
    v = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]]) / dt
    w = float(np.sum(wrap(np.diff(p[k:, 2])))) / dt
    return v, w






def test_tetrapod_forward_at_0_1_mps_for_20_s_holds_speed_and_heading_without_a_fall() -> None:
    robot, engine = make_sim()
    trace = run(robot, engine, cmd.Walk(0.1, 0.0, 0.0), 20.0)
    v, _ = _mean_velocity(trace)
    heading_drift = abs(wrap(trace.pose[-1][2] - trace.pose[0][2]))
    assert abs(v[0] - 0.1) <= 0.015, v
    assert heading_drift <= np.deg2rad(10.0)
    assert not trace.fell()
    a = trace.arrays()
    k = int(round(engine.cycle_time_s / DT))  # after the first cycle (its swings start part-way)
    assert a["mid_swing"][k:].any() and not np.any(a["mid_swing"][k:] & a["contacts"][k:])  # swing feet clear the floor


@pytest.mark.parametrize("vx, vy", [(-0.1, 0.0), (0.0, 0.1), (0.0, -0.1)], ids=["backward", "left", "right"])
def test_tetrapod_backward_and_sideways_hold_speed_and_heading(vx: float, vy: float) -> None:
    robot, engine = make_sim()
    trace = run(robot, engine, cmd.Walk(vx, vy, 0.0), 10.0)
    v, _ = _mean_velocity(trace)
    assert np.linalg.norm(v - [vx, vy]) <= 0.015, v
    assert abs(wrap(trace.pose[-1][2] - trace.pose[0][2])) <= np.deg2rad(10.0)
    assert not trace.fell()


def test_rotating_in_place_at_0_5_rad_s_holds_the_rate_within_15_percent() -> None:
    robot, engine = make_sim()
    trace = run(robot, engine, cmd.Walk(0.0, 0.0, 0.5), 10.0)
    _, w = _mean_velocity(trace)
    assert abs(w - 0.5) <= 0.075, w
    drift = np.linalg.norm(np.asarray(trace.pose[-1][:2]) - trace.pose[0][:2])
    assert drift < 0.1
    assert not trace.fell()


@pytest.mark.parametrize("name", ["tetrapod", "ripple", "wave"])
def test_each_pattern_walks_one_metre_forward_without_a_fall(name: str) -> None:
    robot, engine = make_sim()
    engine.step(cmd.SetPattern(name), DT)
    x0 = robot.true_pose()[0]
    trace = run(robot, engine, cmd.Walk(0.1, 0.0, 0.0), 40.0, until=lambda: robot.true_pose()[0] - x0 >= 1.0)
    assert robot.true_pose()[0] - x0 >= 1.0
    assert not trace.fell()


def test_switching_pattern_while_walking_keeps_walking_without_a_fall() -> None:
    robot, engine = make_sim()
    plan = {
        0.0: cmd.Walk(0.08, 0.0, 0.0), 3.0: cmd.SetPattern("ripple"), 7.0: cmd.SetPattern("wave"), 12.0: cmd.SetPattern("tetrapod"),
    }
    names: list[str] = []

    def source(t: float):
        names.append(engine.pattern_name)
        return plan.get(round(t, 2))

    trace = run(robot, engine, source, 15.0)
    switches = [b for a, b in zip(names, names[1:]) if a != b]
    assert switches == ["ripple", "wave", "tetrapod"]
    assert engine.mode == "walk"
    assert trace.pose[-1][0] - trace.pose[0][0] > 0.6
    assert not trace.fell()


def test_stop_puts_all_feet_down_at_neutral_within_one_cycle_and_the_body_comes_to_rest() -> None:
    robot, engine = make_sim()
    run(robot, engine, cmd.Walk(0.15, 0.0, 0.2), 5.0)
    trace = run(robot, engine, cmd.Stop(), engine.cycle_time_s + 0.3)  # deceleration + one cycle
    assert engine.mode == "stand"
    assert robot.foot_contacts().all()
    assert np.abs(engine.feet - engine.neutral).max() <= engine.params.settle_tol_m
    assert np.linalg.norm(_feet_in_body(robot) - engine.foot_targets, axis=1).max() < 0.01  # sim feet near neutral
    rest = run(robot, engine, None, 0.5)
    moved = np.linalg.norm(np.asarray(rest.pose[-1][:2]) - rest.pose[0][:2])
    assert moved < 0.002
    assert not trace.fell() and not rest.fell()


def test_single_leg_reaches_a_commanded_foot_position_within_5_mm_with_the_body_up() -> None:
    robot, engine = make_sim()
    leg = 0  # L1, lifted forward and up
    target = engine.neutral[leg] + np.array([0.03, 0.0, 0.06])
    trace = run(robot, engine, cmd.LegFoot(leg, tuple(target)), 2.5)
    # the commanded body-frame point against the sim's foot site, seen from the sim's body
    assert np.linalg.norm(_feet_in_body(robot)[leg] - target) <= 0.005
    assert min(trace.height) > 0.09
    assert not trace.fell()
    # and it returns to the stance when the leg is released
    run(robot, engine, cmd.Stop(), 1.0)
    assert engine.mode == "stand" and robot.foot_contacts().all()


def test_single_leg_joint_angles_are_reached_while_seven_legs_stand() -> None:
    robot, engine = make_sim()
    q3 = (0.3, 0.6, -1.2)
    trace = run(robot, engine, cmd.LegJoints(4, q3), 2.0)
    assert np.abs(robot.joint_positions()[4] - q3).max() < 0.03
    assert min(trace.height) > 0.09 and not trace.fell()


def test_power_off_collapses_and_power_on_stands_up_again_without_tipping() -> None:
    robot, engine = make_sim()
    run(robot, engine, cmd.Walk(0.2, 0.0, 0.3), 2.3)  # cut the power mid-stride
    engine.step(cmd.ServoPower(False), DT)
    robot.set_servo_power(False)
    limp = run(robot, engine, None, 1.5)
    assert limp.height[-1] < FALL_HEIGHT_M
    up = stand_up(robot, engine)
    assert engine.standing_still
    assert abs(robot.body_height() - engine.params.body_height_m) < 0.01
    tilt = np.abs(np.asarray(up.rpy)[:, :2]).max()
    assert tilt < np.deg2rad(20.0)
    walk = run(robot, engine, cmd.Walk(0.1, 0.0, 0.0), 3.0)
    assert not walk.fell()


def test_posture_sets_body_height_and_lean_standing_and_while_walking() -> None:
    robot, engine = make_sim()
    run(robot, engine, cmd.Posture(0.13, 0.1, -0.08), 2.0)
    assert abs(robot.body_height() - 0.13) < 0.005
    assert np.allclose(robot.body_rpy()[:2], [0.1, -0.08], atol=0.01)
    trace = run(robot, engine, cmd.Walk(0.1, 0.0, 0.0), 5.0)
    rpy = np.asarray(trace.rpy)[int(SETTLE_S / DT):, :2]
    assert np.allclose(rpy.mean(axis=0), [0.1, -0.08], atol=0.01)
    assert not trace.fell()
