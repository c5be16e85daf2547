"""Foot trajectories: stance moves with the ground, swing lifts and lands with matched velocity."""

from __future__ import annotations

import numpy as np

from gait.foot_trajectory import foot_velocity, hermite5, stance_step, swing_height, touchdown_targets

FEET = np.array([[0.2, 0.15], [-0.2, 0.15], [0.05, -0.25]])


def test_stance_step_is_the_rigid_body_motion_of_ground_points() -> None:
    twist = np.array([0.2, -0.05, 0.7])
    dt = 0.02
    got = stance_step(FEET, twist, dt)
    numeric = FEET + foot_velocity(FEET, twist) * dt
    assert np.allclose(got, numeric, atol=1e-4)  # first order in dt
    fine = FEET.copy()
    for _ in range(1000):
        fine = stance_step(fine, twist, dt / 1000)
    assert np.allclose(got, fine, atol=1e-12)  # exact: composition of small steps
    # a full turn in place brings every point back
    back = FEET.copy()
    for _ in range(100):
        back = stance_step(back, np.array([0.0, 0.0, 2 * np.pi]), 0.01)
    assert np.allclose(back, FEET, atol=1e-9)


def test_swing_starts_and_ends_at_the_given_positions_and_velocities() -> None:
    p0, p1 = FEET[:1], FEET[:1] + [0.08, 0.01]
    v = np.array([[-0.1, 0.02]])
    T, h = 0.4, 1e-6
    assert np.allclose(hermite5(p0, v, p1, v, T, 0.0), p0) and np.allclose(hermite5(p0, v, p1, v, T, 1.0), p1)
    v_start = (hermite5(p0, v, p1, v, T, h) - p0) / (h * T)
    v_end = (p1 - hermite5(p0, v, p1, v, T, 1 - h)) / (h * T)
    assert np.allclose(v_start, v, atol=1e-4) and np.allclose(v_end, v, atol=1e-4)


def test_swing_height_is_zero_with_zero_vertical_speed_at_both_ends_and_peaks_at_mid_swing() -> None:
    s = np.linspace(0.0, 1.0, 1001)
    z = np.array([swing_height(x, 0.04) for x in s])
    assert z[0] == 0.0 and z[-1] == 0.0 and np.all(z >= 0.0)
    assert abs(z.max() - 0.04) < 1e-12 and abs(s[z.argmax()] - 0.5) < 1e-9
    dz = np.diff(z) / np.diff(s)
    assert abs(dz[0]) < 1e-4 and abs(dz[-1]) < 1e-4


def test_touchdown_is_half_a_stride_ahead_so_stance_is_centred_on_neutral() -> None:
    twist = np.array([0.1, 0.0, 0.3])
    stance_s = 0.4
    start = touchdown_targets(FEET, twist, stance_s)
    end = start.copy()
    for _ in range(400):
        end = stance_step(end, twist, stance_s / 400)
    assert np.allclose((start + end) / 2, FEET, atol=2e-3)
