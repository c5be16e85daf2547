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

from types import SimpleNamespace

import numpy as np

from slam.map_io import GridMap
from slam.refine import refine_pose


class MapRefiner:
    """ICP of a scan (robot-frame points) against the occupied cells of ``grid``."""

    def __init__(self, grid: GridMap, distance_m: np.ndarray, iterations: int = 15, search_cells: int = 3,
                 huber_m: float = 0.05, inlier_m: float = 0.1, surface_offset: float = 0.0) -> None:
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

    def refine(self, points: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, float]:
        """(refined pose (3,), inlier fraction 0..1) of ``points`` (K, 2) starting at ``pose`` (3,)."""
        if len(points) < 10:
            return np.asarray(pose, dtype=float).copy(), 0.0
        out = refine_pose(self._grid, points, pose, translation_weight=0.1, rotation_weight=0.1,
                          iterations=self.iterations, search_cells=self.search_cells, occupied_probability=0.5,
                          huber_m=self.huber_m)
        return out, self.inliers(points, out)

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
