"""Static stability: the support polygon of the stance feet and the CoM's margin inside it.

The static stability margin (McGhee and Frank 1968) is the distance from the projection of the
centre of mass onto the ground to the nearest edge of the support polygon (the convex hull of the
feet in stance), positive inside, negative outside (minus the distance to the polygon). With fewer
than three stance feet, or all of them on one line, the polygon has no area: the margin is minus
the distance to that segment or point (0 on it), never positive. No foot at all: -inf.

Plain functions over numpy arrays (N, 2) [m] in any planar frame; the engine calls
``stability_margin`` once per tick, the planners call ``margin_grid`` on many CoM points at once.
"""

from __future__ import annotations

import math

import numpy as np

_EPS_AREA = 1e-12  # [m^2] cross products below this count as collinear


def support_polygon(feet_xy: np.ndarray) -> np.ndarray:
    """Convex hull (K, 2) of points (N, 2), counter-clockwise, without repeated or collinear vertices.

    Andrew's monotone chain. K = 0 for no points, 1 for coincident points, 2 for collinear ones.
    """
    pts = sorted(set(map(tuple, np.asarray(feet_xy, dtype=float).reshape(-1, 2).tolist())))
    if len(pts) <= 2:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= _EPS_AREA:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= _EPS_AREA:
            upper.pop()
        upper.append(p)
    hull = lower[:-1] + upper[:-1]
    if len(hull) < 3:  # all collinear: the two extreme points
        hull = [pts[0], pts[-1]]
    return np.array(hull, dtype=float)


def margin_grid(points_xy: np.ndarray, hull: np.ndarray) -> np.ndarray:
    """Signed margin (M,) of each of the points (M, 2) in the convex ``hull`` (K, 2) from ``support_polygon``.

    Inside: the smallest distance to an edge line (for a convex polygon that is the distance to the
    boundary). Outside, or for a degenerate hull: minus the distance to the hull's boundary.
    """
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    hull = np.asarray(hull, dtype=float).reshape(-1, 2)
    if len(hull) == 0:
        return np.full(len(pts), -np.inf)
    if len(hull) == 1:
        return -np.linalg.norm(pts - hull[0], axis=1)
    a = hull
    b = np.roll(hull, -1, axis=0) if len(hull) >= 3 else hull[::-1]
    edge = b - a  # (K, 2)
    length = np.linalg.norm(edge, axis=1)  # (K,)
    rel = pts[:, None, :] - a[None, :, :]  # (M, K, 2)
    # distance to each edge segment
    s = np.clip(np.einsum("mkj,kj->mk", rel, edge) / (length**2)[None, :], 0.0, 1.0)
    seg = np.linalg.norm(rel - s[..., None] * edge[None, :, :], axis=2).min(axis=1)  # (M,)
    if len(hull) < 3:
        return -seg
    # signed distance to each edge line, positive on the left (inside of a CCW polygon)
    line = (edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0]) / length[None, :]  # (M, K)
    inside = line.min(axis=1)
    return np.where(inside >= 0.0, inside, -seg)


def stability_margin(com_xy, feet_xy: np.ndarray) -> float:
    """Static stability margin [m] of the CoM projection ``com_xy`` (2,) over the stance feet (N, 2).

    The engine's per-tick path: plain floats for the few feet of one tick.
    """
    hull = support_polygon(feet_xy)
    cx, cy = float(com_xy[0]), float(com_xy[1])
    k = len(hull)
    if k == 0:
        return -math.inf
    if k < 3:
        return float(margin_grid(np.array([[cx, cy]]), hull)[0])
    pts = hull.tolist()
    inside = math.inf
    for i in range(k):
        ax, ay = pts[i]
        bx, by = pts[(i + 1) % k]
        ex, ey = bx - ax, by - ay
        d = (ex * (cy - ay) - ey * (cx - ax)) / math.hypot(ex, ey)
        inside = min(inside, d)
    if inside >= 0.0:
        return inside
    return float(margin_grid(np.array([[cx, cy]]), hull)[0])
