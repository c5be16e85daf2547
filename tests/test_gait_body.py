"""Body pose over planted feet: feet in the body frame for shifts and leans."""

from __future__ import annotations

import numpy as np

from gait.body import feet_in_body, feet_in_walk, posture_pose, rotation_rpy

FEET = np.array([[0.2, 0.15, -0.1], [-0.2, 0.15, -0.1], [0.0, -0.25, -0.1]])


def test_rotation_is_orthonormal_and_composes_yaw_pitch_roll() -> None:
    r = rotation_rpy(0.1, -0.2, 0.3)
    assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
    rx = rotation_rpy(0.1, 0, 0)
    ry = rotation_rpy(0, -0.2, 0)
    rz = rotation_rpy(0, 0, 0.3)
    assert np.allclose(r, rz @ ry @ rx)


def test_raising_the_body_lowers_the_feet_in_the_body_frame() -> None:
    got = feet_in_body(FEET, posture_pose(0.13, 0.11, 0.0, 0.0))
    assert np.allclose(got, FEET - [0.0, 0.0, 0.02])


def test_pitching_nose_down_brings_front_feet_up_in_the_body_frame() -> None:
    got = feet_in_body(FEET, posture_pose(0.11, 0.11, 0.0, 0.1))  # positive pitch: nose down (REP 103)
    assert got[0, 2] > FEET[0, 2] and got[1, 2] < FEET[1, 2]


def test_body_and_walk_frames_are_inverse() -> None:
    pose = np.array([0.01, -0.02, 0.015, 0.1, -0.05, 0.2])
    assert np.allclose(feet_in_walk(feet_in_body(FEET, pose), pose), FEET)
