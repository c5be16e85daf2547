"""GaitEngine without the sim: stance speed, support, limits, start/stop, switching, one leg, power."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gait import commands as cmd
from gait.body import rotation_rpy
from gait.engine import GaitEngine
from gait.foot_trajectory import foot_velocity
from gait.kinematics import foot_positions
from spider.robot.description import load_description, neutral_joints

DESC = load_description()
DT = 0.02
MIN_SUPPORT = {"tetrapod": 4, "ripple": 6, "wave": 7}


def _engine(**overrides) -> GaitEngine:
    p = DESC.gait_params()
    return GaitEngine(DESC.geometry(), replace(p, **overrides))


def _run(e: GaitEngine, command, seconds: float, every=None) -> None:
    for k in range(int(round(seconds / DT))):
        e.step(command if k == 0 else None, DT)
        if every is not None:
            every(e)


def test_standing_engine_commands_the_neutral_pose_of_the_description() -> None:
    e = _engine()
    q = e.step(None, DT)
    assert np.allclose(q, neutral_joints(DESC), atol=1e-12)
    assert e.phases.shape == (8,) and e.in_stance.all() and e.foot_targets.shape == (8, 3)


def test_stance_feet_move_at_the_ground_speed_of_the_command() -> None:
    e = _engine(foot_ball_m=0.0)  # no ball rolling: stance feet are exactly ground-fixed
    twist = np.array([0.08, 0.03, 0.2])
    _run(e, cmd.Walk(*twist), 3.1)
    before, stance = e.feet.copy(), e.in_stance.copy()
    e.step(None, DT)
    both = stance & e.in_stance
    moved = (e.feet[both, :2] - before[both, :2]) / DT
    assert both.sum() >= 4
    assert np.allclose(moved, foot_velocity(before[both, :2], twist), atol=2e-3)
    assert np.allclose(e.feet[both, 2], e.neutral[both, 2])


@pytest.mark.parametrize("name", ["tetrapod", "ripple", "wave"])
def test_support_never_drops_below_the_pattern_minimum_and_feet_stay_above_ground(name: str) -> None:
    e = _engine()
    e.step(cmd.SetPattern(name), DT)
    supports, lows = [], []
    def watch(e: GaitEngine) -> None:
        supports.append(e.in_stance.sum())
        lows.append((e.feet[:, 2] - e.neutral[:, 2]).min())

    _run(e, cmd.Walk(0.1, 0.02, 0.1), 8.0, every=watch)
    assert min(supports) >= MIN_SUPPORT[name]
    assert min(lows) >= -1e-12
    assert e.ik_clamped_ticks == 0


def test_swing_feet_lift_by_the_step_height_and_land_softly() -> None:
    e = _engine()
    z = []
    _run(e, cmd.Walk(0.1, 0.0, 0.0), 4.0, every=lambda e: z.append(e.feet[0, 2] - e.neutral[0, 2]))
    z = np.asarray(z)
    assert abs(z.max() - e.params.step_height_m) < 2e-3
    landing = np.flatnonzero((z[:-1] > 0) & (z[1:] == 0))
    assert landing.size >= 3
    assert np.all(z[landing] < 0.002)  # last tick before touch-down is within 2 mm of the floor


def test_command_is_limited_in_speed_yaw_rate_and_acceleration() -> None:
    e = _engine()
    p = e.params
    twists = []
    _run(e, cmd.Walk(2.0, 0.0, 5.0), 4.0, every=lambda e: twists.append(e.twist.copy()))
    t = np.asarray(twists)
    assert np.all(np.hypot(t[:, 0], t[:, 1]) <= p.max_speed_mps + 1e-12)
    assert np.all(np.abs(t[:, 2]) <= p.max_yaw_rate_rad_s + 1e-12)
    dv = np.diff(t, axis=0) / DT
    assert np.all(np.hypot(dv[:, 0], dv[:, 1]) <= p.max_accel_mps2 + 1e-9)
    assert np.all(np.abs(dv[:, 2]) <= p.max_yaw_accel_rad_s2 + 1e-9)
    assert np.all(np.linalg.norm(e.feet[:, :2] - e.neutral[:, :2], axis=1) <= p.max_stride_m / 2 + 0.02)


def test_stop_finishes_the_cycle_with_all_feet_down_at_neutral() -> None:
    e = _engine()
    _run(e, cmd.Walk(0.2, 0.0, 0.3), 3.0)
    ticks = 0
    e.step(cmd.Stop(), DT)
    while e.mode != "stand" and ticks < 200:
        e.step(None, DT)
        ticks += 1
    decel_s = 0.2 / e.params.max_accel_mps2
    assert ticks * DT <= e.cycle_time_s + decel_s + DT
    assert e.in_stance.all() and np.abs(e.feet - e.neutral).max() <= e.params.settle_tol_m
    assert not np.any(e.twist)


def test_switching_pattern_while_walking_never_catches_a_leg_mid_swing() -> None:
    e = _engine()
    _run(e, cmd.Walk(0.08, 0.0, 0.0), 2.0)
    at_switch, names = [], []
    for name in ("ripple", "wave", "tetrapod"):
        for k in range(200):
            before, was = e.feet.copy(), e.pattern_name
            e.step(cmd.SetPattern(name) if k == 0 else None, DT)
            names.append(e.pattern_name)
            if e.pattern_name != was:
                jump = np.linalg.norm(e.feet - before, axis=1).max()
                at_switch.append((jump, e.in_stance.sum(), (e.feet[:, 2] > e.neutral[:, 2]).sum()))
    assert names[-1] == "tetrapod" and len(at_switch) == 3
    for jump, support, lifted in at_switch:
        assert jump < 0.005  # no foot jumps at the switch [m per tick]
        assert lifted == 0  # every foot was down when the pattern changed
        assert support >= 4


def test_commands_repeated_every_tick_change_nothing_after_the_first() -> None:
    once, every = _engine(), _engine()
    once.step(cmd.SetPattern("ripple"), DT)
    every.step(cmd.SetPattern("ripple"), DT)
    for k in range(300):
        c = cmd.Walk(0.08, 0.0, 0.1) if k < 200 else cmd.SetPattern("tetrapod")
        q1 = once.step(c if k in (0, 200) else None, DT)
        q2 = every.step(c, DT)
        assert np.array_equal(q1, q2)


def test_single_leg_foot_and_joint_commands_reach_their_targets_while_seven_legs_stand() -> None:
    e = _engine()
    target = e.neutral[2] + np.array([0.0, 0.03, 0.05])
    _run(e, cmd.LegFoot(2, tuple(target)), 1.5)
    assert e.mode == "single"
    assert np.allclose(e.foot_targets[2], target, atol=1e-9)
    assert np.allclose(np.delete(e.feet, 2, axis=0), np.delete(e.neutral, 2, axis=0))
    q3 = (0.2, 0.5, -1.0)
    _run(e, cmd.LegJoints(2, q3), 1.0)
    assert np.allclose(e.q[2], q3) and np.allclose(foot_positions(e.geom, e.q)[2], e.foot_targets[2])
    assert np.allclose(np.delete(e.q, 2, axis=0), np.delete(neutral_joints(DESC), 2, axis=0))
    _run(e, cmd.Walk(0.1, 0.0, 0.0), 1.0)  # release: the leg swings home, then it walks
    assert e.mode == "walk"


def test_a_leg_command_while_walking_stops_first_then_drives_the_leg() -> None:
    e = _engine()
    _run(e, cmd.Walk(0.1, 0.0, 0.0), 2.0)
    modes = []
    _run(e, cmd.LegJoints(5, (0.0, 0.4, -1.2)), 2.5, every=lambda e: modes.append(e.mode))
    assert modes[0] == "stopping" and modes[-1] == "single"
    assert set(modes[: modes.index("single")]) <= {"stopping", "stand"}  # never drives a leg while walking
    assert np.allclose(e.q[5], (0.0, 0.4, -1.2))


def test_power_off_goes_limp_and_power_on_stands_up_from_lying() -> None:
    e = _engine()
    _run(e, cmd.ServoPower(False), 0.1)
    assert e.mode == "limp"
    heights = []
    _run(e, cmd.ServoPower(True), 3.0, every=lambda e: heights.append(e.height_m))
    assert heights[0] < 0.03 and np.all(np.diff(heights) >= 0)
    assert e.standing_still and e.ik_clamped_ticks == 0


def test_an_engine_started_limp_stands_up_from_lying_at_the_first_power_on() -> None:
    p = DESC.gait_params()
    e = GaitEngine(DESC.geometry(), p, start_limp=True)
    assert e.mode == "limp"
    e.step(cmd.Walk(0.1, 0.0, 0.0), DT)  # held while limp: no motion without power
    e.step(cmd.ServoPower(True), DT)
    assert e.height_m < 0.03 and e.mode == "stand"
    _run(e, None, 2.0)
    assert np.isclose(e.height_m, p.body_height_m) and e.mode == "walk"  # up first, then the held Walk


def test_posture_sets_height_and_lean_at_the_slew_rates() -> None:
    e = _engine()
    _run(e, cmd.Posture(0.12, 0.1, -0.05), 1.0)
    assert np.isclose(e.height_m, 0.12) and np.allclose(e.lean, [0.1, -0.05])
    feet_world = e.foot_targets @ rotation_rpy(0.1, -0.05, 0).T
    assert np.ptp(feet_world[:, 2]) < 1e-9  # feet stay on one level floor under the lean


def test_odometry_integrates_the_executed_twist() -> None:
    e = _engine()
    _run(e, cmd.Walk(0.1, 0.0, 0.0), 5.0)
    pose, cov = e.odometry()
    expected = 0.1 * 5.0 - 0.5 * 0.1**2 / e.params.max_accel_mps2  # minus the acceleration ramp
    assert abs(pose[0] - expected) < 0.003 and abs(pose[1]) < 1e-9
    assert cov[0, 0] > 0 and cov.shape == (3, 3)


def test_bad_commands_name_the_valid_choices() -> None:
    e = _engine()
    with pytest.raises(ValueError, match="tetrapod, ripple, wave"):
        e.step(cmd.SetPattern("gallop"), DT)
    with pytest.raises(ValueError, match="0..7"):
        e.step(cmd.LegJoints(8, (0.0, 0.0, -1.0)), DT)
    with pytest.raises(ValueError, match="finite"):
        e.step(cmd.Walk(float("nan"), 0.0, 0.0), DT)
