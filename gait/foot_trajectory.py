"""Foot trajectories in the walking frame: stance moves with the ground, swing lifts and lands softly.

Stance: a planted foot moves opposite to the body twist (v, w), so its ground speed is zero when
the body follows the command. Swing: a quintic Hermite curve in x, y from lift-off to touch-down
that starts and ends at the stance velocity (no scuff at either end), with zero acceleration at
both ends, and a bump 64 s^3 (1 - s)^3 in z (zero height, vertical velocity and acceleration at
lift-off and touch-down; peak ``step_height`` at mid-swing).
"""

from __future__ import annotations

import math

import numpy as np


def foot_velocity(feet_xy: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """Velocity (N, 2) [m/s] in the body frame of ground-fixed points at feet_xy (N, 2) under twist (vx, vy, wz)."""
    vx, vy, wz = twist
    feet_xy = np.asarray(feet_xy, dtype=float)
    out = np.empty_like(feet_xy)
    out[..., 0] = wz * feet_xy[..., 1] - vx
    out[..., 1] = -(vy + wz * feet_xy[..., 0])
    return out


def stance_step(feet_xy: np.ndarray, twist: np.ndarray, dt: float) -> np.ndarray:
    """Planted feet (N, 2) [m] after the body moved by ``twist`` (vx, vy, wz) for ``dt`` [s] (exact SE(2))."""
    vx, vy, wz = np.asarray(twist, dtype=float).tolist()
    th = wz * dt
    c, s = math.cos(th), math.sin(th)
    if abs(th) < 1e-9:
        dx, dy = vx * dt, vy * dt
    else:  # body displacement along the arc, in the old body frame
        dx = (vx * s - vy * (1 - c)) / wz
        dy = (vx * (1 - c) + vy * s) / wz
    rel = np.asarray(feet_xy, dtype=float) - np.array([dx, dy])
    return rel @ np.array([[c, -s], [s, c]])  # rows: R(th)^T rel


def hermite5(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, duration_s, s) -> np.ndarray:
    """Quintic Hermite point at progress s in [0, 1] (zero end accelerations).

    Positions p0, p1 (..., 2) [m], velocities v0, v1 (..., 2) [m/s]; ``duration_s`` [s] and ``s``
    are scalars or arrays over the leading axes (...,).
    """
    s = _clip01(np.asarray(s, dtype=float))[..., None]
    dur = np.asarray(duration_s, dtype=float)[..., None]
    h00, h10, h01, h11 = _hermite5_basis(s)
    return h00 * p0 + h10 * dur * v0 + h01 * p1 + h11 * dur * v1


def hermite5_point(p0, v0, p1, v1, duration_s: float, s: float) -> tuple[float, float]:
    """``hermite5`` for one foot in plain floats (the engine's per-tick path): p0, v0, p1, v1 are (x, y) pairs."""
    h00, h10, h01, h11 = _hermite5_basis(0.0 if s < 0.0 else 1.0 if s > 1.0 else s)
    dur = duration_s
    x = h00 * p0[0] + h10 * dur * v0[0] + h01 * p1[0] + h11 * dur * v1[0]  # the same arithmetic as hermite5
    y = h00 * p0[1] + h10 * dur * v0[1] + h01 * p1[1] + h11 * dur * v1[1]
    return x, y


def _hermite5_basis(s):
    """The quintic Hermite basis (h00, h10, h01, h11) at s in [0, 1], a float or an array."""
    s3, s4, s5 = s**3, s**4, s**5
    return 1 - 10 * s3 + 15 * s4 - 6 * s5, s - 6 * s3 + 8 * s4 - 3 * s5, 10 * s3 - 15 * s4 + 6 * s5, -4 * s3 + 7 * s4 - 3 * s5


def swing_height(s, step_height_m: float):
    """Foot lift [m] at swing progress s in [0, 1] (scalar or array): 0 at both ends with zero velocity, peak at 0.5."""
    if isinstance(s, (float, int)):  # plain float path (no numpy scalars)
        s = 0.0 if s < 0.0 else 1.0 if s > 1.0 else float(s)
        return float(step_height_m * 64.0 * s**3 * (1.0 - s) ** 3)
    s = _clip01(np.asarray(s, dtype=float))
    z = step_height_m * 64.0 * s**3 * (1.0 - s) ** 3
    return float(z) if z.ndim == 0 else z


def touchdown_targets(neutral_xy: np.ndarray, twist: np.ndarray, stance_time_s: float) -> np.ndarray:
    """Touch-down points (N, 2) [m]: half a stride ahead of neutral, so stance is centred on it."""
    return neutral_xy - 0.5 * stance_time_s * foot_velocity(neutral_xy, twist)


def return_swing(p0: np.ndarray, p1: np.ndarray, s: float, step_height_m: float) -> np.ndarray:
    """A foot (3,) [m] on its way from p0 (3,) back down to p1 (3,) at progress s: minimum jerk, lifted by the bump."""
    s = float(np.clip(s, 0.0, 1.0))
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    out = p0 + (p1 - p0) * blend
    out[2] += swing_height(s, step_height_m)
    return out


def slew_point(p: np.ndarray, goal: np.ndarray, speed: float, dt: float) -> np.ndarray:
    """``p`` moved straight towards ``goal`` by at most speed * dt [m]."""
    delta = np.asarray(goal, dtype=float) - p
    n = float(np.linalg.norm(delta))
    step = speed * dt
    return p + (delta if n <= step else delta * (step / n))


def _clip01(s: np.ndarray) -> np.ndarray:
    """``s`` clipped to [0, 1] (np.clip's overhead is several times that of the two ufuncs on small arrays)."""
    return np.minimum(np.maximum(s, 0.0), 1.0)
