"""The SLAM engine's speed-ups are refactors: each fast path gives the very floats of the simple one.

(slam/preprocess.py's one-pass gate, correlative_matcher.to_uint8's float32 pass, refine.py's per-cell
line normals kept while a submap grows.) The branch-and-bound and max-grid kernels are compared with
their old versions in tests/test_correlative_matcher.py, the tile copies in tests/test_chunked_grid.py.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

import se2
from slam.correlative_matcher import to_uint8
from slam.preprocess import scan_to_points
from slam.probability_grid import ProbabilityGrid
from slam.refine import match_information, refine_pose


def _numpy_scan_to_points(angles, ranges, offsets, min_range_m, max_range_m, velocity, sensor_pose):  # noqa: ANN001, ANN202
    """scan_to_points as numpy calls (the version before the one-pass gate)."""
    keep = np.isfinite(ranges) & (ranges >= min_range_m) & (ranges <= max_range_m)
    a, r = angles[keep], ranges[keep]
    pts = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    if sensor_pose is not None:
        pts = se2.transform_points(sensor_pose, pts)
    if velocity is None or offsets is None or not np.any(velocity) or not np.any(offsets[keep]):
        return pts
    poses = se2.exp(velocity[None, :] * offsets[keep][:, None])
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    return np.stack([poses[:, 0] + c * pts[:, 0] - s * pts[:, 1], poses[:, 1] + s * pts[:, 0] + c * pts[:, 1]], axis=1)


def test_scan_to_points_gives_the_numpy_version_bit_for_bit():
    """NaN, inf, out-of-range readings, a sensor offset, de-skew on and off, an empty scan."""
    rng = np.random.default_rng(11)
    for case in range(300):
        n = int(rng.integers(0, 400))
        angles = np.sort(rng.uniform(-np.pi, np.pi, n))
        ranges = rng.uniform(0.0, 30.0, n)
        ranges[rng.random(n) < 0.1] = np.nan
        ranges[rng.random(n) < 0.02] = np.inf
        offsets = (rng.uniform(0.0, 0.2, n), np.zeros(n), None)[case % 3]
        velocity = rng.normal(0.0, 0.5, 3) if case % 2 else None
        sensor = rng.normal(0.0, 0.3, 3) if case % 4 < 2 else None
        fast = scan_to_points(angles, ranges, offsets, 0.1, 25.0, velocity, sensor)
        simple = _numpy_scan_to_points(angles, ranges, offsets, 0.1, 25.0, velocity, sensor)
        assert fast.shape == simple.shape and np.array_equal(fast, simple), case


def test_to_uint8_rounds_float32_grids_as_numpy_does():
    """Ties to even at exact halves, clipping below 0 and above 1; float64 input takes numpy's path."""
    rng = np.random.default_rng(2)
    prob = (rng.random((120, 90)) * 1.2 - 0.1).astype(np.float32)
    prob[0, :90] = (np.arange(90) * 2 + 0.5).astype(np.float32) / np.float32(255.0)  # k + 1/2 after * 255
    expected = np.round(np.clip(prob, 0.0, 1.0) * 255.0).astype(np.uint8)
    assert np.array_equal(to_uint8(prob), expected)
    assert np.array_equal(to_uint8(prob.astype(np.float64)), np.round(np.clip(prob.astype(np.float64), 0.0, 1.0) * 255.0).astype(np.uint8))


def _room_grid() -> tuple[ProbabilityGrid, np.ndarray]:
    """A 6 x 4 m room with a pillar, three scans inserted from nearby poses."""
    xs, ys = np.arange(-3.0, 3.0, 0.02), np.arange(-2.0, 2.0, 0.02)
    walls = np.concatenate([np.stack([xs, np.full_like(xs, -2.0)], 1), np.stack([xs, np.full_like(xs, 2.0)], 1),
                            np.stack([np.full_like(ys, -3.0), ys], 1), np.stack([np.full_like(ys, 3.0), ys], 1)])
    a = np.linspace(0.0, 2 * np.pi, 60, endpoint=False)
    pillar = np.stack([1.0 + 0.2 * np.cos(a), 0.5 + 0.2 * np.sin(a)], 1)
    world = np.concatenate([walls, pillar])
    grid = ProbabilityGrid(0.05)
    for x in (-0.3, 0.0, 0.3):
        grid.insert(np.array([x, 0.0]), world)
    return grid, world


def _without_cache(grid: ProbabilityGrid) -> SimpleNamespace:
    """The same arrays with no line cache: every normal computed from the cells."""
    return SimpleNamespace(prob=grid.prob.copy(), sums=grid.sums.copy(), counts=grid.counts.copy(),
                           origin=grid.origin.copy(), resolution=grid.resolution)


def test_refinement_with_kept_line_normals_is_the_refinement_without_them():
    """Cold and warm cache, after an insertion (which invalidates it), a second occupancy threshold."""
    grid, world = _room_grid()
    rng = np.random.default_rng(4)
    for step in range(4):
        plain = _without_cache(grid)
        for _ in range(6):
            truth = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2)])
            scan = se2.transform_points(se2.inverse(truth), world[rng.random(len(world)) < 0.3])
            start = truth + rng.normal(0.0, [0.03, 0.03, 0.02])
            for occ in (0.5, 0.6):
                fast = refine_pose(grid, scan, start, start, occupied_probability=occ)
                assert np.array_equal(fast, refine_pose(plain, scan, start, start, occupied_probability=occ))
                info_fast, used_fast = match_information(grid, scan, fast, occupied_probability=occ)
                info, used = match_information(plain, scan, fast, occupied_probability=occ)
                assert used_fast == used and np.array_equal(info_fast, info)
        assert grid.line_cache(0.5)[3] == grid.num_insertions
        grid.insert(np.array([0.1 * step, 0.2]), world + [0.0, 0.01 * step])  # new version (and new normals)
    grid.release_marks()
    assert grid.line_cache(0.5) is None  # finished: nothing kept
