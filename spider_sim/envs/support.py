"""The static stability margin the twin really has: the CoM over the feet touching the floor now.

The gait engine knows a planned margin (its stance feet, its body shift); a policy that drives the
joints itself (Walk-v0, or joint residuals in GaitTune-v0) has none, so the envs measure it in the
twin: the support polygon (``gait.stability.support_polygon``) of the foot centres (x, y) of the
feet in contact (``SimRobot.foot_contacts``: the last physics step's contacts) and the whole
robot's centre of mass, both in the world frame. The margin is ``gait.stability``'s (McGhee and
Frank): positive inside, minus the distance to the polygon outside, never positive with fewer than
three feet, -inf with none. ``signed_margin`` computes it on plain floats for one point, the
outside and degenerate cases included: a flailing Walk-v0 policy spends most steps there, where
``gait.stability.stability_margin`` takes its numpy path (about 100 us a call against 2 us).

The CoM is the mass-weighted mean of the robot's body CoMs (``xipos``, current after
``mj_kinematics``), with the masses read at each reset: a missing leg switched on changes the tibia's.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from gait.stability import support_polygon


def robot_bodies(model: mujoco.MjModel, body: int) -> np.ndarray:
    """Ids of the bodies of the tree ``body`` belongs to (the spider's body and legs)."""
    return np.flatnonzero(model.body_rootid == model.body_rootid[body])


def mass_weights(model: mujoco.MjModel, bodies: np.ndarray) -> np.ndarray:
    """(B,) each body's share of the total mass: the weights of the CoM."""
    mass = model.body_mass[bodies]
    return mass / mass.sum()


def com_xy(data: mujoco.MjData, bodies: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The robot's centre of mass projected on the floor (2,) [m], world frame."""
    return weights @ data.xipos[bodies, :2]


def _segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    ex, ey = bx - ax, by - ay
    length2 = ex * ex + ey * ey
    s = 0.0 if length2 == 0.0 else min(1.0, max(0.0, ((px - ax) * ex + (py - ay) * ey) / length2))
    return math.hypot(px - ax - s * ex, py - ay - s * ey)


def signed_margin(px: float, py: float, hull: list[list[float]]) -> float:
    """Margin [m] of the point (px, py) in a counter-clockwise convex hull (from ``support_polygon``, as a list).

    Inside: the distance to the nearest edge line; outside, or a hull of 1-2 points: minus the
    distance to the boundary; no point at all: -inf (``gait.stability.margin_grid``'s definition).
    """
    k = len(hull)
    if k == 0:
        return -math.inf
    if k == 1:
        return -math.hypot(px - hull[0][0], py - hull[0][1])
    if k == 2:
        return -_segment_distance(px, py, *hull[0], *hull[1])
    inside = math.inf
    for i in range(k):
        ax, ay = hull[i]
        bx, by = hull[(i + 1) % k]
        ex, ey = bx - ax, by - ay
        inside = min(inside, (ex * (py - ay) - ey * (px - ax)) / math.hypot(ex, ey))
    if inside >= 0.0:
        return inside
    return -min(_segment_distance(px, py, *hull[i], *hull[(i + 1) % k]) for i in range(k))


def contact_margin(com: np.ndarray, feet_xyz: np.ndarray, contacts: np.ndarray) -> float:
    """Static stability margin [m] of ``com`` (2,) over the feet (8, 3) whose ``contacts`` (8,) are set."""
    hull = support_polygon(feet_xyz[contacts, :2]).tolist()
    return signed_margin(float(com[0]), float(com[1]), hull)
