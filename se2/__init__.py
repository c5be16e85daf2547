"""SE(2): planar poses (x [m], y [m], yaw [rad]) as (3,) or (N, 3) arrays; the one copy in the project.

The bottom of the layer stack (numpy only): gait, slam, nav, spider and the backends all use it, so
``se2.compose`` means one thing everywhere. Conventions:

- ``compose(a, b)`` = a * b: pose b given in frame a, expressed in a's parent frame.
- ``relative(a, b)`` = a^-1 * b: pose b seen from pose a.
- yaw is wrapped to [-pi, pi) on every result; ``wrap`` leaves an angle already in that interval
  bit for bit unchanged (idempotent), so wrapping twice never moves a pose.
- ``exp`` / ``log`` map a body twist (vx t, vy t, w t) to the pose reached by moving with it for
  unit time (constant-curvature motion) and back.

Vectorised functions take (3,) or (..., 3). On a single (3,) pose they take a scalar path in plain
floats (``math``): numpy's per-call overhead (stack, where) costs tens of microseconds, which adds up
at hundreds of scans per second in SLAM. ``compose3`` / ``relative3`` / ``inverse3`` / ``wrap1`` are
the same scalar paths for code that already holds floats.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["wrap", "wrap1", "compose", "inverse", "relative", "exp", "log", "interpolate", "transform_points",
           "rotate_cov", "increment_cov", "compose3", "inverse3", "relative3"]

_PI = math.pi
_TAU = 2.0 * math.pi
_SMALL_RAD = 1e-9  # below this |w| exp/log use their series (sin w / w -> 1 - w^2/6)


# -- angles ---------------------------------------------------------------------------------------

def wrap1(a: float) -> float:
    """One angle wrapped to [-pi, pi) [rad], in plain floats; an angle already inside is returned as is."""
    if -_PI <= a < _PI:
        return a
    r = (a + _PI) % _TAU - _PI
    return r - _TAU if r >= _PI else r  # (a + pi) % 2pi can round up to 2pi for a just below -pi


def wrap(a: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) wrapped to [-pi, pi) [rad] -> float for a float, array of a's shape otherwise."""
    if isinstance(a, (float, int)):
        return wrap1(float(a))
    a = np.asarray(a, dtype=float)
    inside = (a >= -_PI) & (a < _PI)
    if np.all(inside):
        return a.copy()
    r = np.mod(a + _PI, _TAU) - _PI
    r = np.where(r >= _PI, r - _TAU, r)
    return np.where(inside, a, r)


# -- scalar fast paths (floats in, tuple out) ----------------------------------------------------

def compose3(x: float, y: float, t: float, x2: float, y2: float, t2: float) -> tuple[float, float, float]:
    """(x, y, t) * (x2, y2, t2) in plain floats."""
    c, s = math.cos(t), math.sin(t)
    return x + c * x2 - s * y2, y + s * x2 + c * y2, wrap1(t + t2)


def inverse3(x: float, y: float, t: float) -> tuple[float, float, float]:
    """(x, y, t)^-1 in plain floats."""
    c, s = math.cos(t), math.sin(t)
    return -c * x - s * y, s * x - c * y, wrap1(-t)


def relative3(x: float, y: float, t: float, x2: float, y2: float, t2: float) -> tuple[float, float, float]:
    """(x, y, t)^-1 * (x2, y2, t2) in plain floats."""
    c, s = math.cos(t), math.sin(t)
    dx, dy = x2 - x, y2 - y
    return c * dx + s * dy, -s * dx + c * dy, wrap1(t2 - t)


# -- the group ------------------------------------------------------------------------------------

def _single(a: np.ndarray, b: np.ndarray | None = None) -> bool:
    return a.shape == (3,) and (b is None or b.shape == (3,))


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a * b: pose b given in frame a, expressed in a's parent frame -> (..., 3)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if _single(a, b):
        return np.array(compose3(float(a[0]), float(a[1]), float(a[2]), float(b[0]), float(b[1]), float(b[2])))
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack(np.broadcast_arrays(x, y, wrap(a[..., 2] + b[..., 2])), axis=-1)


def inverse(a: np.ndarray) -> np.ndarray:
    """a^-1 -> (..., 3)."""
    a = np.asarray(a, dtype=float)
    if _single(a):
        return np.array(inverse3(float(a[0]), float(a[1]), float(a[2])))
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, wrap(-a[..., 2])], axis=-1)


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 * b: pose b expressed in the frame of pose a -> (..., 3)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if _single(a, b):
        return np.array(relative3(float(a[0]), float(a[1]), float(a[2]), float(b[0]), float(b[1]), float(b[2])))
    return compose(inverse(a), b)


def exp(xi: np.ndarray) -> np.ndarray:
    """Pose(s) (..., 3) reached by moving with body twist (..., 3) [vx t, vy t, w t] for unit time."""
    xi = np.asarray(xi, dtype=float)
    vx, vy, w = xi[..., 0], xi[..., 1], xi[..., 2]
    small = np.abs(w) < _SMALL_RAD
    ws = np.where(small, 1.0, w)
    a = np.where(small, 1.0 - w * w / 6.0, np.sin(ws) / ws)  # sin(w) / w
    b = np.where(small, w / 2.0, (1.0 - np.cos(ws)) / ws)  # (1 - cos w) / w
    return np.stack([a * vx - b * vy, b * vx + a * vy, w], axis=-1)


def log(pose: np.ndarray) -> np.ndarray:
    """Body twist (..., 3) for unit time that ``exp`` maps to ``pose`` (..., 3); yaw taken as given (wrapped)."""
    pose = np.asarray(pose, dtype=float)
    if _single(pose):
        x, y, w = float(pose[0]), float(pose[1]), float(pose[2])
        if abs(w) < _SMALL_RAD:
            return np.array([x, y, w])
        a, b = np.sin(w) / w, (1.0 - np.cos(w)) / w
        det = a * a + b * b
        return np.array([(a * x + b * y) / det, (-b * x + a * y) / det, w])
    x, y, w = pose[..., 0], pose[..., 1], pose[..., 2]
    small = np.abs(w) < _SMALL_RAD
    ws = np.where(small, 1.0, w)
    a = np.where(small, 1.0, np.sin(ws) / ws)
    b = np.where(small, 0.0, (1.0 - np.cos(ws)) / ws)
    det = a * a + b * b
    return np.stack([(a * x + b * y) / det, (-b * x + a * y) / det, w], axis=-1)


def interpolate(a: np.ndarray, b: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    """Pose(s) a fraction ``s`` [0..1] of the way from a to b -> (..., 3).

    Linear in the local frame of a: a * (s * (a^-1 b)); s may be a float or (N,) beside (N, 3) poses.
    Over the short gaps it is used for (between two odometry or trajectory stamps) it and the
    geodesic a * exp(s log(a^-1 b)) agree to second order; this one is what the SLAM scores were made with.
    """
    d = relative(a, b)
    s = np.asarray(s, dtype=float)
    return compose(a, d * (s[..., None] if s.ndim else s))


def transform_points(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 2) in the frame of ``pose`` (3,) -> parent frame (N, 2)."""
    pose = np.asarray(pose, dtype=float)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    pts = np.asarray(points, dtype=float)
    return np.stack([pose[0] + c * pts[:, 0] - s * pts[:, 1], pose[1] + s * pts[:, 0] + c * pts[:, 1]], axis=1)


def rotate_cov(cov: np.ndarray, yaw: float) -> np.ndarray:
    """Pose covariance (3, 3) of (x, y, yaw) in a frame rotated by ``yaw`` [rad]: R cov R^T."""
    c, s = np.cos(yaw), np.sin(yaw)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return r @ np.asarray(cov, dtype=float) @ r.T


def increment_cov(pose_a: np.ndarray, cov_a: np.ndarray, pose_b: np.ndarray, cov_b: np.ndarray) -> np.ndarray:
    """Covariance (3, 3) of the motion from a to b, from a dead-reckoning filter's cumulative (pose, cov) at both.

    The filter propagates P_b = J P_a J^T + Q with J = d(b)/d(a) = [[1, 0, -(yb - ya)], [0, 1, xb - xa],
    [0, 0, 1]] for any number of steps in between, so the increment's covariance is Q = P_b - J P_a J^T
    (same frame as the inputs; clipped to positive semi-definite against rounding). Pose and covariance
    must be read at the same instant: J's lever arm times a large P_a amplifies any mismatch.
    """
    a, b = np.asarray(pose_a, dtype=float), np.asarray(pose_b, dtype=float)
    j = np.array([[1.0, 0.0, -(b[1] - a[1])], [0.0, 1.0, b[0] - a[0]], [0.0, 0.0, 1.0]])
    q = np.asarray(cov_b, dtype=float) - j @ np.asarray(cov_a, dtype=float) @ j.T
    w, v = np.linalg.eigh(0.5 * (q + q.T))
    return (v * np.maximum(w, 0.0)) @ v.T
