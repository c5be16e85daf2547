"""The static stability margin the twin really has: the CoM over the feet touching the floor now.

The gait engine knows a planned margin (its stance feet, its body shift); a policy that drives the
joints itself (Walk-v0, or joint residuals in GaitTune-v0) has none, so the envs measure it in the
twin: the support polygon (``gait.stability.support_polygon``) of the foot centres (x, y) of the
feet in contact (``SimRobot.foot_contacts``: the last physics step's contacts) and the whole
robot's centre of mass, both in the world frame. The margin is ``gait.stability.stability_margin``
(McGhee and Frank): positive inside, minus the distance to the polygon outside, never positive
with fewer than three feet, -inf with none. ``hull_margin`` is that function compiled (the same
hull and distances; tests/test_envs.py checks them equal): every env step computes it, and a
flailing Walk-v0 policy spends most steps outside the polygon, where the Python version takes
its numpy path (about 100 us a call; compiled, under 1 us).

The CoM is the mass-weighted mean of the robot's body CoMs (``xipos``, current after
``mj_kinematics``), with the masses read at each reset: a missing leg switched on changes the tibia's.
"""

from __future__ import annotations

import math

import mujoco
import numba
import numpy as np

EPS_AREA = 1e-12  # [m^2] gait.stability's _EPS_AREA: cross products below it count as collinear


def robot_bodies(model: mujoco.MjModel, body: int) -> np.ndarray:
    """Ids of the bodies of the tree ``body`` belongs to (the spider's body and legs)."""
    return np.flatnonzero(model.body_rootid == model.body_rootid[body])


def mass_weights(model: mujoco.MjModel, bodies: np.ndarray) -> np.ndarray:
    """(B,) each body's share of the total mass: the weights of the CoM."""
    mass = model.body_mass[bodies]
    return mass / mass.sum()


@numba.njit(cache=True)
def _segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    ex, ey = bx - ax, by - ay
    length2 = ex * ex + ey * ey
    s = 0.0 if length2 == 0.0 else min(1.0, max(0.0, ((px - ax) * ex + (py - ay) * ey) / length2))
    return math.hypot(px - ax - s * ex, py - ay - s * ey)


@numba.njit(cache=True)
def _cross(ox: float, oy: float, ax: float, ay: float, bx: float, by: float) -> float:
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@numba.njit(cache=True)
def hull_margin(px: float, py: float, points: np.ndarray) -> float:
    """Static stability margin [m] of (px, py) over the support polygon of ``points`` (N, 2).

    ``gait.stability.stability_margin`` compiled: the same hull (Andrew's monotone chain over the
    sorted distinct points, dropping turns with cross product <= 1e-12 m^2; collinear points: the
    two extreme ones) and the same signed distance (inside: to the nearest edge line; outside or
    a hull of 1-2 points: minus the distance to the boundary; no point: -inf).
    """
    n = points.shape[0]
    if n == 0:
        return -math.inf
    pts = np.empty((n, 2))  # the distinct points in lexicographic order (sorted(set(...)))
    m = 0
    for i in range(n):
        x, y = points[i, 0], points[i, 1]
        j = m
        while j > 0 and (pts[j - 1, 0] > x or (pts[j - 1, 0] == x and pts[j - 1, 1] > y)):
            j -= 1
        if j > 0 and pts[j - 1, 0] == x and pts[j - 1, 1] == y:
            continue
        for k in range(m, j, -1):
            pts[k] = pts[k - 1]
        pts[j, 0], pts[j, 1] = x, y
        m += 1
    if m == 1:
        return -math.hypot(px - pts[0, 0], py - pts[0, 1])
    if m == 2:
        return -_segment_distance(px, py, pts[0, 0], pts[0, 1], pts[1, 0], pts[1, 1])
    lower, upper = np.empty((m, 2)), np.empty((m, 2))
    nl = 0
    for i in range(m):
        while nl >= 2 and _cross(lower[nl - 2, 0], lower[nl - 2, 1], lower[nl - 1, 0], lower[nl - 1, 1], pts[i, 0], pts[i, 1]) <= EPS_AREA:
            nl -= 1
        lower[nl] = pts[i]
        nl += 1
    nu = 0
    for i in range(m - 1, -1, -1):
        while nu >= 2 and _cross(upper[nu - 2, 0], upper[nu - 2, 1], upper[nu - 1, 0], upper[nu - 1, 1], pts[i, 0], pts[i, 1]) <= EPS_AREA:
            nu -= 1
        upper[nu] = pts[i]
        nu += 1
    size = nl - 1 + nu - 1  # lower[:-1] + upper[:-1]
    verts = np.empty((max(size, 1), 2))
    verts[: nl - 1] = lower[: nl - 1]
    verts[nl - 1 : size] = upper[: nu - 1]
    if size < 3:  # all collinear: the two extreme points
        return -_segment_distance(px, py, pts[0, 0], pts[0, 1], pts[m - 1, 0], pts[m - 1, 1])
    inside = math.inf
    for i in range(size):
        ax, ay = verts[i, 0], verts[i, 1]
        j = (i + 1) % size
        ex, ey = verts[j, 0] - ax, verts[j, 1] - ay
        inside = min(inside, (ex * (py - ay) - ey * (px - ax)) / math.hypot(ex, ey))
    if inside >= 0.0:
        return inside
    out = math.inf
    for i in range(size):
        j = (i + 1) % size
        out = min(out, _segment_distance(px, py, verts[i, 0], verts[i, 1], verts[j, 0], verts[j, 1]))
    return -out


def contact_margin(com: np.ndarray, feet_xyz: np.ndarray, contacts: np.ndarray) -> float:
    """Static stability margin [m] of ``com`` (2,) over the feet (8, 3) whose ``contacts`` (8,) are set."""
    return float(hull_margin(float(com[0]), float(com[1]), np.ascontiguousarray(feet_xyz[contacts, :2])))
