"""Branch-and-bound correlative matcher (slam/correlative_matcher.py) and refinement (slam/refine.py)."""

import numpy as np

from slam.correlative_matcher import (angular_step, discretize_scans, match, max_grid_levels, score_window,
                                      to_uint8)
from slam.preprocess import scan_to_points, voxel_filter
from slam.probability_grid import ProbabilityGrid
from slam.refine import refine_pose
from slam_synthetic import make_world, raycast

RES = 0.05


def scan_at(pose, beams=360):  # noqa: ANN001, ANN201
    occ, origin = make_world()
    angles = np.linspace(-np.pi, np.pi, beams, endpoint=False)
    return scan_to_points(angles, raycast(occ, origin, np.asarray(pose, float), angles, 12.0))


def grid_from(pose, points):  # noqa: ANN001, ANN201
    grid = ProbabilityGrid(RES)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    world = points @ np.array([[c, s], [-s, c]]) + pose[:2]
    for _ in range(3):
        grid.insert(np.asarray(pose[:2], float), world)
    return grid


def test_a_known_lattice_offset_is_recovered_exactly():
    true = np.array([4.0, 3.0, 0.3])
    pts = voxel_filter(scan_at(true), RES)
    grid = grid_from(true, pts)
    step = angular_step(pts, RES)
    start = true - np.array([3 * RES, -2 * RES, 4 * step])
    result = match(max_grid_levels(to_uint8(grid.prob), 4), grid.origin, RES, pts, start, 0.3, 0.2)
    assert result.found
    np.testing.assert_allclose(result.pose, true, atol=1e-9)


def test_branch_and_bound_finds_the_brute_force_optimum():
    true = np.array([8.0, 3.2, -1.0])
    pts = voxel_filter(scan_at(true), RES)
    grid = grid_from(true, pts)
    levels = max_grid_levels(to_uint8(grid.prob), 5)
    start = true + np.array([0.33, -0.21, 0.07])
    result = match(levels, grid.origin, RES, pts, start, 0.5, 0.1)
    step = angular_step(pts, RES)
    n = int(np.ceil(0.1 / step))
    thetas = start[2] + step * np.arange(-n, n + 1)
    rows, cols = discretize_scans(pts, start, thetas, grid.origin, RES)
    brute = max(score_window(levels[0], rows[t], cols[t], 10).max() for t in range(len(thetas)))
    assert abs(result.score - brute) < 1e-12


def test_each_max_grid_level_bounds_its_block():
    rng = np.random.default_rng(3)
    base = rng.integers(0, 256, (37, 29)).astype(np.uint8)
    levels = max_grid_levels(base, 3)
    for d in range(4):
        w = 1 << d
        for r in range(0, 37, 5):
            for c in range(0, 29, 4):
                assert levels[d, r, c] == base[r:r + w, c:c + w].max()


def test_in_a_featureless_corridor_the_motion_prior_keeps_the_prediction():
    xs = np.arange(-3.0, 3.0, 0.02)
    walls = np.concatenate([np.stack([xs, np.full_like(xs, 1.0)], 1), np.stack([xs, np.full_like(xs, -1.0)], 1)])
    grid = ProbabilityGrid(RES)
    for _ in range(3):
        grid.insert(np.zeros(2), walls)
    scan = walls[np.abs(walls[:, 0]) < 2.0]
    start = np.array([0.012, 0.0, 0.0])
    result = match(max_grid_levels(to_uint8(grid.prob), 3), grid.origin, RES, scan, start, 0.4, 0.05,
                   prior_sigma_m=0.3, prior_sigma_rad=0.2)
    assert abs(result.pose[0] - start[0]) < RES  # not slid along the corridor
    refined = refine_pose(grid, scan, result.pose, start)
    assert abs(refined[1]) < 0.005 and abs(refined[0] - start[0]) < 0.02


def test_refinement_reaches_the_continuous_optimum_off_the_lattice():
    true = np.array([6.0, 8.5, 2.0])
    pts = voxel_filter(scan_at(true), 0.025)
    grid = grid_from(true, pts)
    start = true + np.array([0.021, -0.017, 0.004])  # within a cell of the truth, as the lattice leaves it
    refined = refine_pose(grid, pts, start, start)
    assert np.hypot(*(refined[:2] - true[:2])) < 0.003 and abs(refined[2] - true[2]) < 0.001
