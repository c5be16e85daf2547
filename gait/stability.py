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


def margin_grid(points_xy: np.ndarray, hull: np.ndarray, exact_outside: bool = True) -> np.ndarray:
    """Signed margin (M,) of each of the points (M, 2) in the convex ``hull`` (K, 2) from ``support_polygon``.

    Inside: the smallest distance to an edge line (for a convex polygon that is the distance to the
    boundary). Outside, or for a degenerate hull: minus the distance to the hull's boundary.
    ``exact_outside=False`` (planners): outside a proper polygon, the most violated edge line's
    signed distance instead, which has the right sign, is concave like the inside margin, and costs
    a fraction of the exact distance.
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
    length = np.sqrt(edge[:, 0] ** 2 + edge[:, 1] ** 2)  # (K,)
    if len(hull) >= 3:
        # signed distance to each edge line, positive on the left (inside of a CCW polygon)
        nx, ny = -edge[:, 1] / length, edge[:, 0] / length
        line = pts[:, :1] * nx + pts[:, 1:] * ny - (a[:, 0] * nx + a[:, 1] * ny)  # (M, K)
        inside = line.min(axis=1)
        if not exact_outside or inside.min() >= 0.0:
            return inside
        out = inside < 0.0
        result = inside.copy()
        result[out] = -_segment_distance(pts[out], a, edge, length)
        return result
    return -_segment_distance(pts, a, edge, length)


def margin_grids(points_xy: np.ndarray, hulls: list[np.ndarray]) -> np.ndarray:
    """``margin_grid(points, hull, exact_outside=False)`` for many hulls at once -> (H, M); one numpy pass for the planners."""
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    proper = [i for i, h in enumerate(hulls) if len(h) >= 3]
    out = np.empty((len(hulls), len(pts)))
    for i in set(range(len(hulls))) - set(proper):
        out[i] = margin_grid(pts, hulls[i], exact_outside=False)
    if proper:
        k_max = max(len(hulls[i]) for i in proper)
        lines = []  # per hull, k_max rows (nx, ny, c): inside where nx x + ny y - c >= 0; plain floats, the hulls are tiny
        for i in proper:
            a = hulls[i].tolist()
            rows = []
            for j, (ax, ay) in enumerate(a):
                bx, by = a[(j + 1) % len(a)]
                length = math.hypot(bx - ax, by - ay)
                nx, ny = -(by - ay) / length, (bx - ax) / length
                rows.append((nx, ny, nx * ax + ny * ay))
            lines.append(rows + rows[:1] * (k_max - len(rows)))  # the first edge repeated: the same line changes no minimum
        arr = np.array(lines)  # (H', k_max, 3)
        x, y = pts[None, :, None, 0], pts[None, :, None, 1]
        out[proper] = (x * arr[:, None, :, 0] + y * arr[:, None, :, 1] - arr[:, None, :, 2]).min(axis=2)
    return out


def _segment_distance(pts: np.ndarray, a: np.ndarray, edge: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Distance (M,) of points (M, 2) to the nearest of the segments a + s edge, s in [0, 1] (K segments)."""
    rel = pts[:, None, :] - a[None, :, :]  # (M, K, 2)
    s = np.clip(np.einsum("mkj,kj->mk", rel, edge) / (length**2)[None, :], 0.0, 1.0)
    return np.linalg.norm(rel - s[..., None] * edge[None, :, :], axis=2).min(axis=1)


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
