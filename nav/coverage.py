"""How much of a world a map has covered: the exploration score (pure: grids in, a share out)."""

from __future__ import annotations

import numpy as np


def sample_grid(data: np.ndarray, resolution_m: float, origin_xy, xy: np.ndarray, outside: int = -1) -> np.ndarray:
    """Values of an occupancy grid (row 0 = lowest y) at world points (K, 2); ``outside`` beyond its edge."""
    col = np.floor((xy[:, 0] - origin_xy[0]) / resolution_m).astype(np.int64)
    row = np.floor((xy[:, 1] - origin_xy[1]) / resolution_m).astype(np.int64)
    h, w = data.shape
    ok = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    out = np.full(len(xy), outside, dtype=np.int16)
    out[ok] = data[row[ok], col[ok]]
    return out


def mapped_free_share(truth_data: np.ndarray, truth_res: float, truth_origin, map_data: np.ndarray, map_res: float, map_origin,
                      free_thresh: int = 25) -> float:
    """Share of the world's free cells (truth == 0: the reachable free area of a generated world) that the
    map knows as free (0 <= value < free_thresh) at the same place."""
    rows, cols = np.nonzero(truth_data == 0)
    if rows.size == 0:
        return float("nan")
    xy = np.stack([truth_origin[0] + (cols + 0.5) * truth_res, truth_origin[1] + (rows + 0.5) * truth_res], axis=1)
    v = sample_grid(map_data, map_res, map_origin, xy)
    return float(np.mean((v >= 0) & (v < free_thresh)))
