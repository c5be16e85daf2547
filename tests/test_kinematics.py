"""Leg FK/IK: round trip over the whole joint range, clamping of unreachable targets."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gait.kinematics import foot_positions, leg_ik, leg_plane_fk, neutral_feet
from spider.robot.description import load_description

GEOM = load_description().geometry()


def _in_limit_q(u: list[float]) -> np.ndarray:
    u = np.asarray(u, dtype=float).reshape(8, 3)
    return GEOM.lower + u * (GEOM.upper - GEOM.lower)


unit_24 = st.lists(st.floats(0.0, 1.0), min_size=24, max_size=24)


@settings(max_examples=300, deadline=None)
@given(unit_24)
def test_ik_of_fk_returns_the_same_foot_within_a_nanometre(u: list[float]) -> None:
    feet = foot_positions(GEOM, _in_limit_q(u))
    q, ok = leg_ik(GEOM, feet)
    assert ok.all()
    assert np.max(np.abs(foot_positions(GEOM, q) - feet)) < 1e-9


@settings(max_examples=200, deadline=None)
@given(unit_24)
def test_ik_recovers_the_joint_angles_away_from_the_coxa_axis(u: list[float]) -> None:
    q0 = _in_limit_q(u)
    r, _ = leg_plane_fk(GEOM, q0[:, 1], q0[:, 2])
    q, ok = leg_ik(GEOM, foot_positions(GEOM, q0))
    far = np.abs(r) > 1e-3  # on the coxa axis the coxa angle is arbitrary
    assert ok.all()
    assert np.max(np.abs(q - q0)[far], initial=0.0) < 1e-6


def test_foot_behind_the_coxa_axis_is_reachable() -> None:
    q0 = np.tile(np.deg2rad([10.0, -70.0, -165.0]), (8, 1))
    r, _ = leg_plane_fk(GEOM, q0[:, 1], q0[:, 2])
    assert np.all(r < 0)
    q, ok = leg_ik(GEOM, foot_positions(GEOM, q0))
    assert ok.all()
    assert np.allclose(q, q0, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-0.6, 0.6), min_size=24, max_size=24))
def test_unreachable_targets_give_finite_in_limit_angles_and_a_false_flag(xyz: list[float]) -> None:
    target = np.asarray(xyz).reshape(8, 3)
    q, ok = leg_ik(GEOM, target)
    assert np.all(np.isfinite(q))
    assert np.all(q >= GEOM.lower) and np.all(q <= GEOM.upper)
    reached = np.linalg.norm(foot_positions(GEOM, q) - target, axis=1) < 1e-9
    assert np.array_equal(ok, reached)


def test_far_target_is_clamped_towards_it() -> None:
    feet = neutral_feet(GEOM, 0.15, 0.11, 0.012)
    far = GEOM.mount + 3.0 * (feet - GEOM.mount)
    q, ok = leg_ik(GEOM, far)
    assert not ok.any()
    got = foot_positions(GEOM, q)
    assert np.all(np.linalg.norm(got - far, axis=1) < np.linalg.norm(feet - far, axis=1))


def test_neutral_stance_is_reachable_with_the_knee_up() -> None:
    q, ok = leg_ik(GEOM, neutral_feet(GEOM, 0.15, 0.11, 0.012))
    assert ok.all() and np.all(q[:, 2] < 0)


_SAMPLES = GEOM.lower + np.random.default_rng(0).random((20000, 3)) * (GEOM.upper - GEOM.lower)  # (S, 3)
_SAMPLE_R, _SAMPLE_Z = leg_plane_fk(GEOM, _SAMPLES[:, 1], _SAMPLES[:, 2])


def _sampled_feet(leg: int) -> np.ndarray:
    heading = GEOM.yaw[leg] + _SAMPLES[:, 0]
    return GEOM.mount[leg] + np.stack([_SAMPLE_R * np.cos(heading), _SAMPLE_R * np.sin(heading), _SAMPLE_Z], axis=-1)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-0.4, 0.4), min_size=24, max_size=24))
def test_an_unreachable_target_goes_to_the_nearest_reachable_point(xyz: list[float]) -> None:
    target = np.asarray(xyz).reshape(8, 3)
    q, ok = leg_ik(GEOM, target)
    got = np.linalg.norm(foot_positions(GEOM, q) - target, axis=1)
    for leg in np.flatnonzero(~ok):
        nearest_sampled = np.linalg.norm(_sampled_feet(leg) - target[leg], axis=1).min()
        assert got[leg] <= nearest_sampled + 1e-9
