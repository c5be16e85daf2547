"""Chunked grids: tiles exist only where scans reached, and chunked storage gives the dense values exactly."""

from __future__ import annotations

import math

import numpy as np

from slam.chunked_grid import TILE, ChunkedGrid
from slam.correlative_matcher import to_uint8
from slam.occupancy_map import accumulate_tiles, occupancy_map
from slam.probability_grid import ProbabilityGrid
from slam.raycast import ray_cells


def _ring_scan(n: int = 90, r: float = 2.0) -> np.ndarray:
    a = np.linspace(-math.pi, math.pi, n, endpoint=False)
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def _dense_reference(poses, scans, origin, res, w, h, p_hit=0.8, p_free=0.35):  # noqa: ANN001, ANN202
    """The textbook dense log-odds map (hits win, each cell once per scan), loops in Python."""
    logodds = np.zeros((h, w), dtype=np.float32)
    seen = np.zeros((h, w), dtype=bool)
    l_hit, l_free = np.float32(math.log(p_hit / (1 - p_hit))), np.float32(math.log(p_free / (1 - p_free)))
    bc, br = np.empty(2 * (h + w) + 4, dtype=np.int64), np.empty(2 * (h + w) + 4, dtype=np.int64)
    for pose, pts in zip(poses, scans):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        world = np.stack([pose[0] + c * pts[:, 0] - s * pts[:, 1], pose[1] + s * pts[:, 0] + c * pts[:, 1]], axis=1)
        uv = (world - origin) / res
        u0, v0 = (pose[:2] - origin) / res
        done = np.zeros((h, w), dtype=bool)
        for u, v in uv:
            col, row = math.floor(u), math.floor(v)
            if 0 <= row < h and 0 <= col < w and not done[row, col]:
                done[row, col] = True
                logodds[row, col] = min(logodds[row, col] + l_hit, np.float32(8.0))
                seen[row, col] = True
        for u, v in uv:
            n = ray_cells(float(u0), float(v0), float(u), float(v), bc, br)
            for m in range(n - 1):
                col, row = bc[m], br[m]
                if 0 <= row < h and 0 <= col < w and not done[row, col]:
                    done[row, col] = True
                    logodds[row, col] = max(logodds[row, col] + l_free, np.float32(-8.0))
                    seen[row, col] = True
    p = 1.0 / (1.0 + np.exp(-logodds.astype(np.float64)))
    return np.where(seen, np.round(100 * p), -1).astype(np.int8)


def _l_walk() -> tuple[np.ndarray, list[np.ndarray]]:
    """40 m east then 40 m north, a scan of 2 m radius every 0.5 m."""
    east = [(x, 0.0, 0.0) for x in np.arange(0.0, 40.0, 0.5)]
    north = [(40.0, y, math.pi / 2) for y in np.arange(0.0, 40.0, 0.5)]
    poses = np.array(east + north)
    return poses, [_ring_scan() for _ in poses]


def test_occupancy_tiles_follow_an_l_shaped_walk():
    poses, scans = _l_walk()
    res = 0.05
    grid = occupancy_map(poses, scans, res)
    h, w = grid.shape
    world = [np.stack([p[0] + np.cos(p[2]) * s[:, 0] - np.sin(p[2]) * s[:, 1],
                       p[1] + np.sin(p[2]) * s[:, 0] + np.cos(p[2]) * s[:, 1]], axis=1) for p, s in zip(poses, scans)]
    tiles = accumulate_tiles(poses, scans, world, np.array(grid.origin[:2]), res, w, h)
    assert tiles.lost == 0  # every cell a ray crossed had its tile
    box_tiles = math.ceil(w / TILE) * math.ceil(h / TILE)
    # the walk's 4 m wide strip along 80 m covers a small part of its 44 x 44 m box (about 1/6 with 1.6 m tiles)
    assert tiles.tile_count < 0.25 * box_tiles
    seen_cells = int(np.count_nonzero(grid.data >= 0))
    assert tiles.tile_count * TILE * TILE < 3 * seen_cells
    # every tile holds something seen, and nothing seen lies outside a tile
    for tc, tr in tiles.tile_keys():
        assert (grid.data[tr * TILE:(tr + 1) * TILE, tc * TILE:(tc + 1) * TILE] >= 0).any()
    # memory: the tiles, not the box
    assert tiles.nbytes < 0.4 * box_tiles * TILE * TILE * 9  # 9 bytes a cell: log-odds, seen, mark


def test_chunked_occupancy_map_equals_the_dense_reference():
    rng = np.random.default_rng(3)
    poses = np.c_[np.cumsum(rng.normal(0.3, 0.2, 25)), np.cumsum(rng.normal(0.0, 0.2, 25)), rng.uniform(-3, 3, 25)]
    scans = []
    for _ in poses:
        a = np.sort(rng.uniform(-math.pi, math.pi, 60))
        r = rng.uniform(0.3, 6.0, 60)
        scans.append(np.stack([r * np.cos(a), r * np.sin(a)], axis=1))
    grid = occupancy_map(poses, scans, 0.05)
    h, w = grid.shape
    ref = _dense_reference(poses, scans, np.array(grid.origin[:2]), 0.05, w, h)
    assert np.array_equal(grid.data, ref)
    assert (grid.data >= 0).sum() > 1000


def test_finished_probability_grid_keeps_tiles_and_gives_the_same_values():
    g = ProbabilityGrid(0.05)
    for x in np.arange(0.0, 30.0, 0.25):  # a corridor walk east, then north: an L
        g.insert(np.array([x, 0.0]), _ring_scan(120, 1.5) + [x, 0.0])
    for y in np.arange(0.0, 30.0, 0.25):
        g.insert(np.array([30.0, y]), _ring_scan(120, 1.5) + [30.0, y])
    prob, sums, counts = g.prob.copy(), g.sums.copy(), g.counts.copy()
    dense_bytes = prob.nbytes + sums.nbytes + counts.nbytes
    g.release_marks()
    # the crop the dense grid made before chunking: the seen cells' bounding box
    seen = prob > 0
    rows, cols = np.flatnonzero(seen.any(axis=1)), np.flatnonzero(seen.any(axis=0))
    crop = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    # probabilities kept as uint8 (p * 255, what the loop-closure search uses): to 1/255, unknown stays 0
    assert np.array_equal(g.prob_uint8(), to_uint8(prob[crop]))
    assert np.abs(g.prob - prob[crop]).max() <= 0.5 / 255 + 1e-6 and np.array_equal(g.prob > 0, prob[crop] > 0)
    assert np.array_equal(g.sums, sums[crop])
    assert np.array_equal(g.counts, counts[crop])
    assert g.chunks is not None and g.nbytes < 0.3 * dense_bytes


def test_chunked_grid_round_trip_and_growth():
    rng = np.random.default_rng(0)
    a = np.zeros((70, 90), dtype=np.float32)
    a[5:9, 3:80] = rng.random((4, 77))
    a[60, 85] = 1.0
    keep = a > 0
    g = ChunkedGrid.from_dense({"a": a}, -37, 11, keep, tile=16)
    assert np.array_equal(g.to_dense("a", -37, 11, 90, 70), a)
    assert g.tile_count == len({((c - 37) // 16, (r + 11) // 16) for r, c in zip(*np.nonzero(keep))})
    s = g.slot(100, -50, create=True)  # far away: the directory grows, nothing is lost
    g.pools["a"][s, 0, 0] = 7.0
    assert np.array_equal(g.to_dense("a", -37, 11, 90, 70), a)
    assert g.to_dense("a", 1600, -800, 1, 1)[0, 0] == 7.0
    assert g.slot(5, 5) == -1
