"""Servo layer: joint angle <-> servo angle <-> pulse <-> PCA9685 ticks (spider/robot/servo.py)."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spider.robot.description import load_description, neutral_joints
from spider.errors import JointTargetError
from spider.robot.servo import ServoLayer, pca9685_frequency, pca9685_prescale

DESC = load_description()


def test_prescale_and_frequency_match_the_pca9685_driver_at_50_hz():
    assert pca9685_prescale(25e6, 50.0) == 121
    assert pca9685_frequency(25e6, 50.0) == pytest.approx(50.03, abs=0.01)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_angle_to_ticks_to_angle_is_within_one_tick_everywhere_in_range(seed):
    layer = ServoLayer(DESC)
    rng = np.random.default_rng(seed)
    q = rng.uniform(DESC.joint_lower_rad, DESC.joint_upper_rad)
    back = layer.ticks_to_joints(layer.joints_to_ticks(q))
    assert np.all(np.abs(back - q) <= layer.tick_resolution_rad() + 1e-12)


def test_one_tick_is_about_0_44_servo_degrees_at_50_hz():
    layer = ServoLayer(DESC)
    assert np.rad2deg(layer.tick_resolution_rad()) == pytest.approx(0.44, abs=0.01)


def test_out_of_limit_targets_are_clamped_and_counted():
    layer = ServoLayer(DESC)
    q = neutral_joints(DESC)
    q[0, 0] = 3.0  # far beyond the coxa limit
    q[5, 2] = -3.0
    ticks = layer.joints_to_ticks(q)
    back = layer.ticks_to_joints(ticks)
    assert back[0, 0] == pytest.approx(DESC.joint_upper_rad[0, 0], abs=layer.tick_resolution_rad()[0, 0])
    assert back[5, 2] == pytest.approx(DESC.joint_lower_rad[5, 2], abs=layer.tick_resolution_rad()[5, 2])
    assert layer.clamp_events == 2


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_target_raises_and_leaves_the_previous_targets_in_place(bad):
    layer = ServoLayer(DESC)
    good = layer.joints_to_ticks(neutral_joints(DESC)).copy()
    q = neutral_joints(DESC)
    q[3, 1] = bad
    with pytest.raises(JointTargetError, match="leg 3 joint 1"):
        layer.joints_to_ticks(q)
    np.testing.assert_array_equal(layer.last_ticks, good)


def test_wrong_shape_raises():
    with pytest.raises(JointTargetError, match="shape"):
        ServoLayer(DESC).joints_to_ticks(np.zeros((8, 2)))


def test_direction_mirrors_the_right_side_servos():
    layer = ServoLayer(DESC)
    q = neutral_joints(DESC)
    servo = layer.joint_to_servo_deg(q)
    # Same joint angles on both sides: mirrored femur/tibia servos sit mirrored about mid range.
    np.testing.assert_allclose(servo[0, 1:] - 90.0, -(servo[4, 1:] - 90.0))
    np.testing.assert_allclose(servo[0, 0], servo[4, 0])


def test_trim_shifts_the_pulse_but_not_the_joint_angle():
    q = neutral_joints(DESC)
    trim = np.zeros((8, 3))
    trim[2, 1] = 5.0  # servo degrees
    plain, trimmed = ServoLayer(DESC), ServoLayer(DESC.with_trims(trim))
    t0, t1 = plain.joints_to_ticks(q), trimmed.joints_to_ticks(q)
    assert t1[2, 1] - t0[2, 1] == pytest.approx(5.0 / 180.0 * 2000e-6 * 50.03 * 4096, abs=1)
    assert np.count_nonzero(t1 != t0) == 1
    assert trimmed.ticks_to_joints(t1)[2, 1] == pytest.approx(q[2, 1], abs=trimmed.tick_resolution_rad()[2, 1])


def test_reference_clock_calibration_changes_the_ticks():
    fast = dataclasses.replace(DESC, boards=tuple(dataclasses.replace(b, reference_clock_hz=26.5e6) for b in DESC.boards))
    q = neutral_joints(DESC)
    assert not np.array_equal(ServoLayer(DESC).joints_to_ticks(q), ServoLayer(fast).joints_to_ticks(q))
