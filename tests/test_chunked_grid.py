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
    # uint8 tiles + hit-cell statistics: 6 % of the dense float32 layers here (float32 tiles made it 10 %)
    assert g.chunks is not None and g.chunks.pools["prob"].dtype == np.uint8 and g.nbytes < 0.08 * dense_bytes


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


def _old_from_dense(arrays, col0, row0, keep, tile):  # noqa: ANN001, ANN202
    """ChunkedGrid.from_dense as it was: tiles found with ufunc.at, allocated and filled one by one in Python."""
    h, w = keep.shape
    specs = {name: (a.dtype, a.shape[2:]) for name, a in arrays.items()}
    tr, tc = (np.arange(h) + row0) // tile, (np.arange(w) + col0) // tile
    tr_u, r_inv = np.unique(tr, return_inverse=True)
    tc_u, c_inv = np.unique(tc, return_inverse=True)
    any_rows = np.zeros((len(tr_u), w), dtype=bool)
    np.logical_or.at(any_rows, r_inv, keep)
    used = np.zeros((len(tr_u), len(tc_u)), dtype=bool)
    np.logical_or.at(used.T, c_inv, any_rows.T)
    grid = ChunkedGrid(specs, tile=tile, capacity=int(used.sum()) or 1)
    if used.any():
        grid.cover_tiles(int(tc_u[0]), int(tr_u[0]), int(tc_u[-1]), int(tr_u[-1]))
    for i, j in zip(*np.nonzero(used)):
        s = grid.slot(int(tc_u[j]), int(tr_u[i]), create=True)
        ra, rb = max(int(tr_u[i]) * tile - row0, 0), min((int(tr_u[i]) + 1) * tile - row0, h)
        ca, cb = max(int(tc_u[j]) * tile - col0, 0), min((int(tc_u[j]) + 1) * tile - col0, w)
        lr, lc = ra + row0 - int(tr_u[i]) * tile, ca + col0 - int(tc_u[j]) * tile
        for name, a in arrays.items():
            grid.pools[name][s, lr:lr + rb - ra, lc:lc + cb - ca] = a[ra:rb, ca:cb]
    return grid


def _old_to_dense(grid, name, col0, row0, width, height, fill=0):  # noqa: ANN001, ANN202
    dt, extra = grid.specs[name]
    out = np.full((height, width) + extra, fill, dtype=dt)
    t, pool = grid.tile, grid.pools[name]
    for s in range(grid.tile_count):
        tc, tr = grid.keys[s]
        ca, cb = max(tc * t, col0), min((tc + 1) * t, col0 + width)
        ra, rb = max(tr * t, row0), min((tr + 1) * t, row0 + height)
        if ca < cb and ra < rb:
            out[ra - row0:rb - row0, ca - col0:cb - col0] = pool[s, ra - tr * t:rb - tr * t, ca - tc * t:cb - tc * t]
    return out


def test_dense_copies_in_and_out_of_tiles_are_what_the_python_loops_made():
    """The numba tile copies are a refactor: same slots, keys, directory and pools; same dense crops
    (negative origins, a layer with a trailing axis, crops that cut tiles and reach past every tile)."""
    rng = np.random.default_rng(5)
    for case in range(25):
        h, w, tile = int(rng.integers(1, 80)), int(rng.integers(1, 80)), int(rng.choice([1, 4, 16]))
        col0, row0 = int(rng.integers(-50, 50)), int(rng.integers(-50, 50))
        keep = rng.random((h, w)) < rng.choice([0.0, 0.02, 0.3])
        arrays = {"prob": rng.integers(0, 256, (h, w)).astype(np.uint8), "sums": rng.random((h, w, 2)).astype(np.float32)}
        new, old = ChunkedGrid.from_dense(arrays, col0, row0, keep, tile), _old_from_dense(arrays, col0, row0, keep, tile)
        assert new.tile_count == old.tile_count and np.array_equal(new.directory, old.directory), case
        assert np.array_equal(new.dir_origin, old.dir_origin) and np.array_equal(new.tile_keys(), old.tile_keys())
        for name in arrays:
            assert np.array_equal(new.pools[name][: new.tile_count], old.pools[name][: old.tile_count])
            for _ in range(3):
                box = (col0 + int(rng.integers(-20, w)), row0 + int(rng.integers(-20, h)), int(rng.integers(0, 90)), int(rng.integers(0, 90)))
                assert np.array_equal(new.to_dense(name, *box, fill=3), _old_to_dense(old, name, *box, fill=3)), (case, name, box)
