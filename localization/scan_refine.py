"""Scan-to-map refinement of the filter's estimate: the SLAM front end's ICP against the saved map.

A particle cloud's mean is as good as its spread (centimetres to a decimetre); scan matching
against the map is as good as the map. slam/refine.py's point-to-line ICP needs an occupancy grid
with per-cell mean end points; a saved map has only cells, so every occupied cell's mean is its
centre moved ``surface_offset`` cells toward its free 4-neighbours: the side the rays came from,
where the wall's surface is. 0 keeps the centre (unbiased when walls fall anywhere in their cells);
0.5 puts it on the cell edge (exact when the walls lie on the map's lattice, as a SLAM map of a
rasterised world, the sim, does). The result is trusted only when enough points end near a wall
(inliers) afterwards.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numba
import numpy as np

from slam.map_io import GridMap
from slam.refine import match_information, refine_pose


class MapRefiner:
    """ICP of a scan (robot-frame points) against the occupied cells of ``grid``."""

    def __init__(self, grid: GridMap, distance_m: np.ndarray, iterations: int = 15, search_cells: int = 3,
                 huber_m: float = 0.05, inlier_m: float = 0.1, surface_offset: float = 0.0, prior_weight: float = 0.1) -> None:
        occ = grid.occupied()
        counts = occ.astype(np.int32)
        sums = np.full(occ.shape + (2,), 0.5)  # cell-centre means (in cells, relative to the cell corner)
        free = np.pad((grid.data >= 0) & (grid.data <= 25), 1)
        toward_x = free[1:-1, 2:].astype(float) - free[1:-1, :-2]  # +1: free on the +x side
        toward_y = free[2:, 1:-1].astype(float) - free[:-2, 1:-1]
        sums[..., 0] += surface_offset * toward_x
        sums[..., 1] += surface_offset * toward_y
        sums[~occ] = 0.0
        self._grid = SimpleNamespace(prob=occ.astype(np.float64), sums=sums, counts=counts,
                                     origin=np.asarray(grid.origin[:2], dtype=float), resolution=float(grid.resolution))
        self.map = grid
        self.distance_m = distance_m  # (H, W) distance field of the same map [m]
        self.iterations, self.search_cells, self.huber_m, self.inlier_m = iterations, search_cells, huber_m, inlier_m
        self.prior_weight = prior_weight

    def refine(self, points: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, float]:
        """(refined pose (3,), inlier fraction 0..1) of ``points`` (K, 2) starting at ``pose`` (3,)."""
        if len(points) < 10:
            return np.asarray(pose, dtype=float).copy(), 0.0
        out = refine_pose(self._grid, points, pose, translation_weight=self.prior_weight, rotation_weight=self.prior_weight,
                          iterations=self.iterations, search_cells=self.search_cells, occupied_probability=0.5,
                          huber_m=self.huber_m)
        return out, self.inliers(points, out)

    def information(self, points: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Sum of J^T J (3, 3) of the point-to-line residuals [m] at ``pose``: the match's information per
        unit point variance [1 / m^2] (slam/refine.py's match_information)."""
        return match_information(self._grid, points, pose, self.search_cells - 1, 0.5)[0]

    def inliers(self, points: np.ndarray, pose: np.ndarray) -> float:
        """Fraction of ``points`` within ``inlier_m`` of an occupied cell at ``pose``."""
        c, s = np.cos(pose[2]), np.sin(pose[2])
        x = pose[0] + c * points[:, 0] - s * points[:, 1]
        y = pose[1] + s * points[:, 0] + c * points[:, 1]
        rc = self.map.world_to_cell(np.stack([x, y], axis=1))
        h, w = self.distance_m.shape
        ok = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
        d = np.full(len(points), np.inf)
        d[ok] = self.distance_m[rc[ok, 0], rc[ok, 1]]
        return float(np.mean(d <= self.inlier_m))


@numba.njit(cache=True)
def _normal_equations(dist, gx, gy, px, py, x, y, th, ox, oy, inv_res, max_d):  # noqa: ANN001
    """Gauss-Newton terms of sum d(T p)^2 over points whose bilinear distance is below max_d.

    dist, gx, gy: (H, W) distance field [m] and its gradient [m per m] at cell centres.
    Returns (H (3, 3), g (3,), cost, inliers)."""
    h, w = dist.shape
    c, s = math.cos(th), math.sin(th)
    hm = np.zeros((3, 3))
    g = np.zeros(3)
    cost = 0.0
    n_in = 0
    for k in range(px.shape[0]):
        wx = x + c * px[k] - s * py[k]
        wy = y + s * px[k] + c * py[k]
        fc = (wx - ox) * inv_res - 0.5  # cell-centre coordinates
        fr = (wy - oy) * inv_res - 0.5
        c0, r0 = int(math.floor(fc)), int(math.floor(fr))
        if c0 < 0 or r0 < 0 or c0 + 1 >= w or r0 + 1 >= h:
            continue
        a, b = fc - c0, fr - r0
        w00, w01, w10, w11 = (1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b
        d = w00 * dist[r0, c0] + w01 * dist[r0, c0 + 1] + w10 * dist[r0 + 1, c0] + w11 * dist[r0 + 1, c0 + 1]
        if d > max_d:
            continue
        dx = w00 * gx[r0, c0] + w01 * gx[r0, c0 + 1] + w10 * gx[r0 + 1, c0] + w11 * gx[r0 + 1, c0 + 1]
        dy = w00 * gy[r0, c0] + w01 * gy[r0, c0 + 1] + w10 * gy[r0 + 1, c0] + w11 * gy[r0 + 1, c0 + 1]
        jt = dx * (-s * px[k] - c * py[k]) + dy * (c * px[k] - s * py[k])
        j0, j1 = dx, dy
        hm[0, 0] += j0 * j0
        hm[0, 1] += j0 * j1
        hm[0, 2] += j0 * jt
        hm[1, 1] += j1 * j1
        hm[1, 2] += j1 * jt
        hm[2, 2] += jt * jt
        g[0] += j0 * d
        g[1] += j1 * d
        g[2] += jt * d
        cost += d * d
        n_in += 1
    hm[1, 0], hm[2, 0], hm[2, 1] = hm[0, 1], hm[0, 2], hm[1, 2]
    return hm, g, cost, n_in


class FieldRefiner:
    """Scan-to-map refinement by Gauss-Newton on the map's distance field (bilinear, sub-cell).

    The cost is the sum of squared distances from the end points to the nearest occupied cell
    centre (Cartographer's Ceres matcher does the same on a smoothed probability grid); points
    farther than ``max_d_m`` (people, furniture moved since the map) do not count. A weak prior
    (``prior_weight``, per point, in m^2 per m^2 / rad^2) keeps a degenerate direction (a corridor's
    length) where the start put it.
    """

    def __init__(self, grid: GridMap, distance_m: np.ndarray, iterations: int = 10, max_d_m: float = 0.15,
                 prior_weight: float = 1e-3) -> None:
        self.map = grid
        self.dist = np.ascontiguousarray(distance_m, dtype=np.float64)
        gy, gx = np.gradient(self.dist, grid.resolution)
        self.gx, self.gy = np.ascontiguousarray(gx), np.ascontiguousarray(gy)
        self.iterations, self.max_d_m, self.prior_weight = iterations, max_d_m, prior_weight
        self.inlier_m = 0.1

    def information(self, points: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Sum of J^T J (3, 3) of the distance residuals [m] at ``pose`` (points within max_d_m)."""
        px, py = np.ascontiguousarray(points[:, 0], dtype=np.float64), np.ascontiguousarray(points[:, 1], dtype=np.float64)
        g = self.map
        return _normal_equations(self.dist, self.gx, self.gy, px, py, float(pose[0]), float(pose[1]), float(pose[2]),
                                 float(g.origin[0]), float(g.origin[1]), 1.0 / g.resolution, self.max_d_m)[0]

    def refine(self, points: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, float]:
        """(refined pose (3,), fraction of points within max_d_m at it) of ``points`` (K, 2) from ``pose`` (3,)."""
        start = np.asarray(pose, dtype=float)
        if len(points) < 10:
            return start.copy(), 0.0
        px, py = np.ascontiguousarray(points[:, 0], dtype=np.float64), np.ascontiguousarray(points[:, 1], dtype=np.float64)
        g = self.map
        ox, oy, inv = float(g.origin[0]), float(g.origin[1]), 1.0 / g.resolution
        x = start.copy()
        n_in = 0
        for _ in range(self.iterations):
            hm, grad, _, n_in = _normal_equations(self.dist, self.gx, self.gy, px, py, x[0], x[1], x[2], ox, oy, inv, self.max_d_m)
            if n_in < 10:
                return start.copy(), 0.0
            lam = self.prior_weight * n_in
            hm = hm + lam * np.eye(3)
            grad = grad + lam * (x - start) * np.array([1.0, 1.0, 1.0])
            step = np.linalg.solve(hm, -grad)
            x = x + step
            if abs(step[0]) < 1e-4 and abs(step[1]) < 1e-4 and abs(step[2]) < 1e-5:
                break
        _, _, _, n_in = _normal_equations(self.dist, self.gx, self.gy, px, py, x[0], x[1], x[2], ox, oy, inv, self.max_d_m)
        x[2] = math.atan2(math.sin(x[2]), math.cos(x[2]))
        return x, n_in / len(points)
