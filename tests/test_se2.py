"""Property tests of se2/: the group laws, exp/log, interpolation, wrap interval, and that the scalar
fast paths (single poses, compose3 ...) agree with the vectorised ones."""

import ast
import math
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import se2

ROOT = Path(__file__).resolve().parents[1]
coord = st.floats(-50.0, 50.0, allow_nan=False)
angle = st.floats(-20.0, 20.0, allow_nan=False)
pose = st.tuples(coord, coord, angle).map(lambda p: np.array(p))
poses = st.integers(1, 6).flatmap(lambda n: st.tuples(arrays(float, n, elements=coord), arrays(float, n, elements=coord),
                                                      arrays(float, n, elements=angle)).map(lambda c: np.stack(c, axis=1)))
ATOL = 1e-9


def same_pose(a: np.ndarray, b: np.ndarray, atol: float = ATOL) -> None:
    """Equal as poses: positions close, yaw difference close to 0 modulo 2 pi."""
    a, b = np.asarray(a), np.asarray(b)
    np.testing.assert_allclose(a[..., :2], b[..., :2], atol=atol)
    np.testing.assert_allclose(np.abs(se2.wrap(a[..., 2] - b[..., 2] + 0.5) - 0.5), 0.0, atol=atol)


def in_interval(a) -> bool:  # noqa: ANN001
    a = np.asarray(a)
    return bool(np.all((a >= -math.pi) & (a < math.pi)))


@given(st.floats(-1e6, 1e6, allow_nan=False))
def test_wrap_lands_in_minus_pi_to_pi_and_keeps_the_angle(a):
    w = se2.wrap(a)
    assert isinstance(w, float) and in_interval(w)
    assert abs(math.remainder(w - a, 2 * math.pi)) < 1e-9 * max(1.0, abs(a))
    assert se2.wrap(w) == w  # idempotent, bit for bit
    assert se2.wrap(np.array([a]))[0] == w == se2.wrap1(a)  # float, array and scalar paths agree


def test_wrap_edges():
    assert se2.wrap(math.pi) == -math.pi and se2.wrap(-math.pi) == -math.pi
    assert se2.wrap(3 * math.pi) == -math.pi
    below = np.nextafter(-math.pi, -4.0)  # (a + pi) % 2pi rounds up to 2pi here: must still come out < pi
    assert in_interval(se2.wrap(below)) and in_interval(se2.wrap(np.array([below, math.pi, 7.0])))
    assert se2.wrap(0.1) == 0.1  # an angle inside is returned untouched


@given(pose, pose, pose)
def test_compose_is_associative(a, b, c):
    same_pose(se2.compose(se2.compose(a, b), c), se2.compose(a, se2.compose(b, c)), atol=1e-7)


@given(pose, pose)
def test_inverse_and_relative_round_trip(a, b):
    same_pose(se2.compose(a, se2.inverse(a)), np.zeros(3))
    same_pose(se2.compose(se2.inverse(a), a), np.zeros(3))
    same_pose(se2.compose(a, se2.relative(a, b)), b, atol=1e-7)
    same_pose(se2.relative(a, b), se2.compose(se2.inverse(a), b), atol=1e-7)
    same_pose(se2.inverse(se2.inverse(a)), a)
    assert in_interval(se2.compose(a, b)[2]) and in_interval(se2.inverse(a)[2]) and in_interval(se2.relative(a, b)[2])


@given(poses, pose)
def test_vectorised_and_single_pose_paths_agree(many, b):
    one = np.stack([se2.compose(p, b) for p in many])
    np.testing.assert_allclose(se2.compose(many, b), one, atol=1e-12)
    np.testing.assert_allclose(se2.relative(many, np.broadcast_to(b, many.shape)), np.stack([se2.relative(p, b) for p in many]), atol=1e-9)
    np.testing.assert_allclose(se2.inverse(many), np.stack([se2.inverse(p) for p in many]), atol=1e-12)
    np.testing.assert_allclose(se2.log(many), np.stack([se2.log(p) for p in many]), atol=1e-9)
    assert np.allclose(se2.compose3(*many[0], *b), se2.compose(many[0], b), atol=0)
    assert np.allclose(se2.relative3(*many[0], *b), se2.relative(many[0], b), atol=0)
    assert np.allclose(se2.inverse3(*many[0]), se2.inverse(many[0]), atol=0)


@given(st.tuples(coord, coord, st.floats(-3.1, 3.1)).map(np.array))
def test_exp_log_round_trip(xi):
    np.testing.assert_allclose(se2.log(se2.exp(xi)), xi, atol=1e-7)
    same_pose(se2.exp(se2.log(se2.exp(xi))), se2.exp(xi), atol=1e-7)


def test_exp_is_constant_curvature_motion():
    # a quarter turn at 1 m/s on a 1 m radius ends at (1, 1) facing +y; zero rotation is a straight line
    np.testing.assert_allclose(se2.exp(np.array([math.pi / 2, 0.0, math.pi / 2])), [1.0, 1.0, math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(se2.exp(np.array([2.0, -1.0, 0.0])), [2.0, -1.0, 0.0])
    np.testing.assert_allclose(se2.exp(np.array([1.0, 0.0, 1e-12])), [1.0, 5e-13, 1e-12], atol=1e-15)


@given(pose, pose)
def test_interpolation_endpoints_and_midpoint(a, b):
    same_pose(se2.interpolate(a, b, 0.0), a)
    same_pose(se2.interpolate(a, b, 1.0), b, atol=1e-7)
    mid = se2.interpolate(a, b, 0.5)
    np.testing.assert_allclose(se2.relative(a, mid), 0.5 * se2.relative(a, b), atol=1e-7)  # halfway in a's frame
    both = se2.interpolate(np.stack([a, a]), np.stack([b, b]), np.array([0.0, 0.5]))
    same_pose(both[0], a)
    same_pose(both[1], mid, atol=1e-7)


@given(pose, arrays(float, (5, 2), elements=coord))
def test_transform_points_is_compose_on_positions(p, pts):
    as_poses = np.concatenate([pts, np.zeros((5, 1))], axis=1)
    np.testing.assert_allclose(se2.transform_points(p, pts), se2.compose(p, as_poses)[:, :2], atol=1e-9)


@given(st.floats(-10.0, 10.0))
def test_rotate_cov_rotates_the_position_block_and_keeps_yaw_variance(yaw):
    cov = np.diag([4.0, 1.0, 0.3])
    out = se2.rotate_cov(cov, yaw)
    c, s = math.cos(yaw), math.sin(yaw)
    along = np.array([c, s])  # the old x axis, now pointing along yaw
    assert abs(along @ out[:2, :2] @ along - 4.0) < 1e-9
    assert abs(out[2, 2] - 0.3) < 1e-12 and np.allclose(out, out.T)
    np.testing.assert_allclose(se2.rotate_cov(out, -yaw), cov, atol=1e-9)


@settings(max_examples=20)
@given(angle)
def test_gait_odometry_keeps_its_heading_in_the_interval(dth):
    from gait.odometry import GaitOdometry  # the gait integrates its heading with se2.wrap1

    odo = GaitOdometry()
    for _ in range(5):
        odo.integrate(np.array([0.1, 0.0, dth]), 1.0)
    assert in_interval(odo.pose[2])


def test_se2_imports_only_numpy():
    tree = ast.parse((ROOT / "se2" / "__init__.py").read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert names <= {"math", "numpy", "__future__"}, names
