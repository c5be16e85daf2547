"""The final occupancy map: log-odds over all keyframe scans at their optimised poses, with exact
ray traversal (raycast.py) for free space, rendered as a slam.map_io.GridMap (nav_msgs conventions).
The log-odds live in tiles that exist only where a ray reached (slam/chunked_grid.py), so memory
follows the area seen (the hospital log's 335 x 395 m box held 30+ bytes per cell before); only the
int8 GridMap spans the bounding box.

Thrun, Burgard, Fox, "Probabilistic Robotics", ch. 9 (inverse sensor model, log-odds). Per scan a
cell is updated at most once, hits win over passes; cells never observed stay unknown (-1).
"""

from __future__ import annotations

import math

import numba
import numpy as np

import se2
from slam.chunked_grid import TILE, TILE_MASK, TILE_SHIFT, ChunkedGrid, tile_slot
from slam.map_io import GridMap
from slam.raycast import ray_cells


@numba.njit(cache=True, nogil=True)
def _accumulate(directory, keys, count, tile, logodds, seen, marks, mark, u0, v0, us, vs, h, w, l_hit, l_free,  # noqa: ANN001
                l_min, l_max):
    lost = 0
    # cells here are inside [0, w) x [0, h): non-negative, so shifts and masks give tile and cell in it
    for k in range(len(us)):
        c, r = int(math.floor(us[k])), int(math.floor(vs[k]))
        if 0 <= r < h and 0 <= c < w:
            s = tile_slot(directory, 0, 0, keys, count, TILE, c, r)
            if s < 0:
                lost += 1
                continue
            i, j = r & TILE_MASK, c & TILE_MASK
            if marks[s, i, j] != mark:
                marks[s, i, j] = mark
                logodds[s, i, j] = min(logodds[s, i, j] + l_hit, l_max)
                seen[s, i, j] = True
    bc = np.empty(2 * (h + w) + 4, dtype=np.int64)
    br = np.empty(2 * (h + w) + 4, dtype=np.int64)
    last_tc, last_tr, s = -1, -1, -1
    for k in range(len(us)):
        n = ray_cells(u0, v0, us[k], vs[k], bc, br)
        for m in range(n - 1):
            c, r = bc[m], br[m]
            if 0 <= r < h and 0 <= c < w:
                tc, tr = c >> TILE_SHIFT, r >> TILE_SHIFT
                if tc != last_tc or tr != last_tr:  # consecutive cells of a ray share a tile mostly
                    s = tile_slot(directory, 0, 0, keys, count, TILE, c, r)
                    last_tc, last_tr = tc, tr
                if s < 0:
                    lost += 1
                    last_tc = -1
                    continue
                i, j = r & TILE_MASK, c & TILE_MASK
                if marks[s, i, j] != mark:
                    marks[s, i, j] = mark
                    logodds[s, i, j] = max(logodds[s, i, j] + l_free, l_min)
                    seen[s, i, j] = True
    return lost


@numba.njit(cache=True, nogil=True)
def _mark_tiles(mask, u0, v0, us, vs):  # noqa: ANN001
    """Tiles the rays cross (a tile-level traversal of the same segments) into mask; returns how many were new."""
    th, tw = mask.shape
    bc = np.empty(2 * (th + tw) + 4, dtype=np.int64)
    br = np.empty(2 * (th + tw) + 4, dtype=np.int64)
    new = 0
    for k in range(len(us)):
        n = ray_cells(u0 / TILE, v0 / TILE, us[k] / TILE, vs[k] / TILE, bc, br)
        for m in range(n):
            c, r = bc[m], br[m]
            if 0 <= r < th and 0 <= c < tw and not mask[r, c]:
                mask[r, c] = True
                new += 1
    return new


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
    starts = [pose[:2] if sensor_xy is None else se2.transform_points(pose, np.asarray(sensor_xy[i], dtype=float)[None])[0]
              for i, pose in enumerate(poses)]
    tiles = accumulate_tiles(poses, scans, world, origin, resolution_m, w, h, p_hit, p_free, max_logodds, starts)
    keys = tiles.tile_keys()
    data = np.full((h, w), -1, dtype=np.int8)  # the only array over the whole bounding box (1 byte a cell)
    n, t, batch = tiles.tile_count, TILE, 256  # tiles per batch: bounds the float64 temporaries
    for a in range(0, n, batch):
        b = min(a + batch, n)
        p = 1.0 / (1.0 + np.exp(-tiles.pools["logodds"][a:b].astype(np.float64)))
        vals = np.where(tiles.pools["seen"][a:b], np.round(100 * p), -1).astype(np.int8)
        for (tc, tr), v in zip(keys[a:b], vals):
            rows, cols = min(t, h - tr * t), min(t, w - tc * t)
            data[tr * t:tr * t + rows, tc * t:tc * t + cols] = v[:rows, :cols]
    return GridMap(data=data, resolution=float(resolution_m), origin=(float(origin[0]), float(origin[1]), 0.0))


def accumulate_tiles(poses: np.ndarray, scans: list[np.ndarray], world: list[np.ndarray], origin: np.ndarray,
                     resolution_m: float, w: int, h: int, p_hit: float = 0.8, p_free: float = 0.35,
                     max_logodds: float = 8.0, starts: list[np.ndarray] | None = None) -> ChunkedGrid:
    """Log-odds (``logodds`` float32, ``seen`` bool) tiles of the scans, cells counted from ``origin``, inside (w, h).

    starts: per scan, the world point its rays start from (default: the pose's position)."""
    if starts is None:
        starts = [pose[:2] for pose in poses]
    tiles = ChunkedGrid({"logodds": (np.float32, ()), "seen": (np.bool_, ()), "marks": (np.uint16, ())}, tile=TILE)
    tiles.cover_tiles(0, 0, (w - 1) // TILE, (h - 1) // TILE)
    l_hit, l_free = math.log(p_hit / (1 - p_hit)), math.log(p_free / (1 - p_free))
    # size the pools once from a tile-level traversal of every ray (cheap: 1/32 of the cells), so they
    # do not grow (a growth holds the old and the new pools at once) and carry no spare half
    mask = np.zeros(tiles.directory.shape, dtype=np.bool_)
    estimate, k = 0, 0
    for start, pts in zip(starts, scans):
        if len(pts):
            uv = (world[k] - origin) / resolution_m
            u0, v0 = (start - origin) / resolution_m
            estimate += _mark_tiles(mask, float(u0), float(v0), np.ascontiguousarray(uv[:, 0]), np.ascontiguousarray(uv[:, 1]))
            k += 1
    tiles.reserve(int(estimate * 1.01) + 64)
    tiles.lost = 0  # cells skipped for want of a reserved tile (never seen; a test checks it stays 0)
    k = 0
    for start, pts in zip(starts, scans):
        if not len(pts):
            continue
        uv = (world[k] - origin) / resolution_m
        k += 1
        mark = (k - 1) % 65535 + 1  # per-scan marks in uint16: start over (all zero) after 65535 scans
        if mark == 1 and k > 1:
            tiles.pools["marks"][:] = 0
        u0, v0 = (start - origin) / resolution_m
        scan_tiles = np.zeros(tiles.directory.shape, dtype=np.bool_)  # this scan's tiles, tile-level traversal
        _mark_tiles(scan_tiles, float(u0), float(v0), np.ascontiguousarray(uv[:, 0]), np.ascontiguousarray(uv[:, 1]))
        tiles.reserve(int(np.count_nonzero(scan_tiles & (tiles.directory < 0))) + 16)  # + corners the traversal rounds past
        pl = tiles.pools
        tiles.lost += _accumulate(tiles.directory, tiles.keys, tiles.count, TILE, pl["logodds"], pl["seen"], pl["marks"], np.uint16(mark),
                    float(u0), float(v0), np.ascontiguousarray(uv[:, 0]), np.ascontiguousarray(uv[:, 1]), h, w, l_hit,
                    l_free, -max_logodds, max_logodds)
    return tiles
