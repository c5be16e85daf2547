"""The final occupancy map: log-odds over all keyframe scans at their optimised poses, with exact
ray traversal (raycast.py) for free space, rendered as a slam.map_io.GridMap (nav_msgs conventions).

Thrun, Burgard, Fox, "Probabilistic Robotics", ch. 9 (inverse sensor model, log-odds). Per scan a
cell is updated at most once, hits win over passes; cells never observed stay unknown (-1).
Storage is chunked (CHUNK x CHUNK cells, allocated only where a ray passed; the original design's
BigMap of MapChunks), so memory follows the area seen, not the bounding box (the Freiburg hospital's
is 335 x 395 m); only the int8 GridMap that is written out covers the whole box.
"""

from __future__ import annotations

import math

import numba
import numpy as np

import se2
from slam.map_io import GridMap
from slam.raycast import ray_cells


CHUNK = 64  # [cells] side of the map's storage chunks: memory follows the area the scans reached


@numba.njit(cache=True)
def _touch(chunk_ids, u0, v0, us, vs):  # noqa: ANN001
    """Mark (with 0) every chunk a ray from (u0, v0) to each end point passes (traversal at chunk scale)."""
    h, w = chunk_ids.shape
    cap = 2 * (h + w) + 4
    bc = np.empty(cap, dtype=np.int64)
    br = np.empty(cap, dtype=np.int64)
    for k in range(len(us)):
        n = ray_cells(u0 / CHUNK, v0 / CHUNK, us[k] / CHUNK, vs[k] / CHUNK, bc, br)
        for m in range(n):
            c, r = bc[m], br[m]
            if 0 <= r < h and 0 <= c < w:
                chunk_ids[r, c] = 0


@numba.njit(cache=True)
def _accumulate(chunk_ids, logodds, seen, marks, mark, u0, v0, us, vs, l_hit, l_free, l_min, l_max):  # noqa: ANN001
    """Log-odds update of one scan on chunked storage: cell (r, c) lives in chunk chunk_ids[r // CHUNK, c // CHUNK]."""
    ch, cw = chunk_ids.shape
    h, w = ch * CHUNK, cw * CHUNK
    for k in range(len(us)):
        c, r = int(math.floor(us[k])), int(math.floor(vs[k]))
        if 0 <= r < h and 0 <= c < w:
            i = chunk_ids[r // CHUNK, c // CHUNK]
            rr, cc = r % CHUNK, c % CHUNK
            if i >= 0 and marks[i, rr, cc] != mark:
                marks[i, rr, cc] = mark
                logodds[i, rr, cc] = min(logodds[i, rr, cc] + l_hit, l_max)
                seen[i, rr, cc] = True
    bc = np.empty(2 * (h + w) + 4, dtype=np.int64)
    br = np.empty(2 * (h + w) + 4, dtype=np.int64)
    for k in range(len(us)):
        n = ray_cells(u0, v0, us[k], vs[k], bc, br)
        for m in range(n - 1):
            c, r = bc[m], br[m]
            if 0 <= r < h and 0 <= c < w:
                i = chunk_ids[r // CHUNK, c // CHUNK]
                rr, cc = r % CHUNK, c % CHUNK
                if i >= 0 and marks[i, rr, cc] != mark:
                    marks[i, rr, cc] = mark
                    logodds[i, rr, cc] = max(logodds[i, rr, cc] + l_free, l_min)
                    seen[i, rr, cc] = True


def occupancy_map(poses: np.ndarray, scans: list[np.ndarray], resolution_m: float = 0.05,
                  p_hit: float = 0.8, p_free: float = 0.35, margin_m: float = 0.5, max_logodds: float = 8.0,
                  sensor_xy: list[np.ndarray] | None = None) -> GridMap:
    """GridMap from scans (list of (K, 2) end points, body frame) taken at ``poses`` (N, 3) [m, rad].

    sensor_xy: per scan, where its rays start in the body frame (default: the body origin).

    Cell values: -1 unknown, else round(100 * p) of the posterior occupancy probability.
    """
    poses = np.asarray(poses, dtype=float)
    world = [se2.transform_points(p, s) for p, s in zip(poses, scans) if len(s)]
    every = np.concatenate(world + [poses[:, :2]]) if len(poses) else np.zeros((1, 2))
    lo, hi = every.min(axis=0) - margin_m, every.max(axis=0) + margin_m
    origin = np.floor(lo / resolution_m) * resolution_m
    w, h = (np.ceil((hi - origin) / resolution_m)).astype(int) + 1
    chunk_ids = np.full((-(-h // CHUNK), -(-w // CHUNK)), -1, dtype=np.int64)
    rays = []  # (sensor u, v, end points uv) per scan, in cells
    k = 0
    for i, (pose, pts) in enumerate(zip(poses, scans)):
        if not len(pts):
            continue
        uv = (world[k] - origin) / resolution_m
        k += 1
        start = pose[:2] if sensor_xy is None else se2.transform_points(pose, np.asarray(sensor_xy[i], dtype=float)[None])[0]
        u0, v0 = (start - origin) / resolution_m
        rays.append((float(u0), float(v0), np.ascontiguousarray(uv[:, 0]), np.ascontiguousarray(uv[:, 1])))
        _touch(chunk_ids, *rays[-1])
    touched = chunk_ids == 0
    chunk_ids[touched] = np.arange(int(touched.sum()))
    n = int(touched.sum())
    logodds = np.zeros((n, CHUNK, CHUNK), dtype=np.float32)
    seen = np.zeros((n, CHUNK, CHUNK), dtype=np.bool_)
    marks = np.zeros((n, CHUNK, CHUNK), dtype=np.int32)
    l_hit, l_free = math.log(p_hit / (1 - p_hit)), math.log(p_free / (1 - p_free))
    for k, (u0, v0, us, vs) in enumerate(rays):
        _accumulate(chunk_ids, logodds, seen, marks, np.int32(k + 1), u0, v0, us, vs, l_hit, l_free, -max_logodds, max_logodds)
    del marks
    data = np.full((chunk_ids.shape[0] * CHUNK, chunk_ids.shape[1] * CHUNK), -1, dtype=np.int8)
    for r, c in zip(*np.nonzero(chunk_ids >= 0)):
        i = chunk_ids[r, c]
        p = 1.0 / (1.0 + np.exp(-logodds[i].astype(np.float64)))
        data[r * CHUNK:(r + 1) * CHUNK, c * CHUNK:(c + 1) * CHUNK] = np.where(seen[i], np.round(100 * p), -1)
    return GridMap(data=data[:h, :w].copy(), resolution=float(resolution_m), origin=(float(origin[0]), float(origin[1]), 0.0))
