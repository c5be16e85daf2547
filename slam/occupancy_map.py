"""The final occupancy map: log-odds over all keyframe scans at their optimised poses, with exact
ray traversal (raycast.py) for free space, rendered as a slam.map_io.GridMap (nav_msgs conventions).

Thrun, Burgard, Fox, "Probabilistic Robotics", ch. 9 (inverse sensor model, log-odds). Per scan a
cell is updated at most once, hits win over passes; cells never observed stay unknown (-1).
"""

from __future__ import annotations

import math

import numba
import numpy as np

import se2
from slam.map_io import GridMap
from slam.raycast import ray_cells


@numba.njit(cache=True)
def _accumulate(logodds, seen, marks, mark, u0, v0, us, vs, l_hit, l_free, l_min, l_max):  # noqa: ANN001
    h, w = logodds.shape
    for k in range(len(us)):
        c, r = int(math.floor(us[k])), int(math.floor(vs[k]))
        if 0 <= r < h and 0 <= c < w and marks[r, c] != mark:
            marks[r, c] = mark
            logodds[r, c] = min(logodds[r, c] + l_hit, l_max)
            seen[r, c] = True
    bc = np.empty(2 * (h + w) + 4, dtype=np.int64)
    br = np.empty(2 * (h + w) + 4, dtype=np.int64)
    for k in range(len(us)):
        n = ray_cells(u0, v0, us[k], vs[k], bc, br)
        for m in range(n - 1):
            c, r = bc[m], br[m]
            if 0 <= r < h and 0 <= c < w and marks[r, c] != mark:
                marks[r, c] = mark
                logodds[r, c] = max(logodds[r, c] + l_free, l_min)
                seen[r, c] = True


def occupancy_map(poses: np.ndarray, scans: list[np.ndarray], resolution_m: float = 0.05,
                  p_hit: float = 0.8, p_free: float = 0.35, margin_m: float = 0.5) -> GridMap:
    """GridMap from scans (list of (K, 2) end points, sensor frame) taken at ``poses`` (N, 3) [m, rad].

    Cell values: -1 unknown, else round(100 * p) of the posterior occupancy probability.
    """
    poses = np.asarray(poses, dtype=float)
    world = [se2.transform_points(p, s) for p, s in zip(poses, scans) if len(s)]
    every = np.concatenate(world + [poses[:, :2]]) if len(poses) else np.zeros((1, 2))
    lo, hi = every.min(axis=0) - margin_m, every.max(axis=0) + margin_m
    origin = np.floor(lo / resolution_m) * resolution_m
    w, h = (np.ceil((hi - origin) / resolution_m)).astype(int) + 1
    logodds = np.zeros((h, w), dtype=np.float32)
    seen = np.zeros((h, w), dtype=np.bool_)
    marks = np.zeros((h, w), dtype=np.int32)
    l_hit, l_free = math.log(p_hit / (1 - p_hit)), math.log(p_free / (1 - p_free))
    k = 0
    for pose, pts in zip(poses, scans):
        if not len(pts):
            continue
        uv = (world[k] - origin) / resolution_m
        k += 1
        u0, v0 = (pose[:2] - origin) / resolution_m
        _accumulate(logodds, seen, marks, np.int32(k), float(u0), float(v0), np.ascontiguousarray(uv[:, 0]),
                    np.ascontiguousarray(uv[:, 1]), l_hit, l_free, -8.0, 8.0)
    p = 1.0 / (1.0 + np.exp(-logodds.astype(np.float64)))
    data = np.where(seen, np.round(100 * p), -1).astype(np.int8)
    return GridMap(data=data, resolution=float(resolution_m), origin=(float(origin[0]), float(origin[1]), 0.0))
