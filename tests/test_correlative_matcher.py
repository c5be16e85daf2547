"""Branch-and-bound correlative matcher (slam/correlative_matcher.py) and refinement (slam/refine.py)."""

import numba
import numpy as np

from slam.correlative_matcher import (_branch_and_bound, _prior_factor, _score, angular_step, discretize_scans, match,
                                      max_grid_levels, score_window, to_uint8)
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


def _old_max_grid_levels(base, depth):  # noqa: ANN001, ANN202
    """The numpy precomputation the numba kernel replaced (row max, then column max, per level)."""
    h, w = base.shape
    levels = np.zeros((depth + 1, h, w), dtype=np.uint8)
    levels[0] = base
    for d in range(1, depth + 1):
        s = 1 << (d - 1)
        rows = levels[d - 1].copy()
        if s < h:
            np.maximum(rows[:-s], levels[d - 1][s:], out=rows[:-s])
        cur = rows.copy()
        if s < w:
            np.maximum(cur[:, :-s], rows[:, s:], out=cur[:, :-s])
        levels[d] = cur
    return levels


@numba.njit(cache=True)
def _old_branch_and_bound(levels, rows, cols, win, min_sum, theta_factor, inv2s2):  # noqa: ANN001, ANN202
    """The branch-and-bound as it was before its nodes were scored four children (and a top row) per pass."""
    depth = levels.shape[0] - 1
    n_theta = rows.shape[0]
    top = 1 << depth
    side = (2 * win) // top + 1
    cap = n_theta * side * side + 8 * (depth + 2)
    st = np.empty((cap, 4), np.int64)
    st_s = np.empty(cap, np.float64)
    n = 0
    for t in range(n_theta):
        for i in range(side):
            for j in range(side):
                dr, dc = -win + i * top, -win + j * top
                s = (_score(levels[depth], top, rows[t], cols[t], dr, dc) * theta_factor[t]
                     * _prior_factor(dr, dc, top, inv2s2))
                if s > min_sum:
                    st[n, 0], st[n, 1], st[n, 2], st[n, 3], st_s[n] = t, dr, dc, depth, s
                    n += 1
    order = np.argsort(st_s[:n], kind="mergesort")
    st[:n], st_s[:n] = st[:n][order], st_s[:n][order]
    best_s, best_t, best_r, best_c = min_sum, -1, 0, 0
    ch = np.empty((4, 4), np.int64)
    cs = np.empty(4, np.float64)
    while n > 0:
        n -= 1
        t, dr, dc, d, s = st[n, 0], st[n, 1], st[n, 2], st[n, 3], st_s[n]
        if s <= best_s:
            continue
        if d == 0:
            best_s, best_t, best_r, best_c = s, t, dr, dc
            continue
        half = 1 << (d - 1)
        m = 0
        for a in range(2):
            for b in range(2):
                r2, c2 = dr + a * half, dc + b * half
                if r2 > win or c2 > win:
                    continue
                s2 = (_score(levels[d - 1], half, rows[t], cols[t], r2, c2) * theta_factor[t]
                      * _prior_factor(r2, c2, half, inv2s2))
                if s2 > best_s:
                    k = m
                    while k > 0 and cs[k - 1] > s2:
                        ch[k], cs[k] = ch[k - 1], cs[k - 1]
                        k -= 1
                    ch[k, 0], ch[k, 1], ch[k, 2], ch[k, 3], cs[k] = t, r2, c2, d - 1, s2
                    m += 1
        for k in range(m):
            st[n], st_s[n] = ch[k], cs[k]
            n += 1
    return best_t, best_r, best_c, best_s


def test_the_precomputation_and_the_search_give_what_the_simpler_kernels_gave_bit_for_bit():
    """The faster kernels (one numba pass per level; four children per pass over the points) are a refactor:
    same grids, same optimum, same tie-break, on grids with few distinct values (many ties), points off
    every edge of the grid, with and without the motion prior."""
    rng = np.random.default_rng(7)
    for case in range(60):
        h, w, depth = int(rng.integers(1, 90)), int(rng.integers(1, 90)), int(rng.integers(0, 7))
        base = (rng.integers(0, 4, (h, w)) * 60).astype(np.uint8)  # 4 values: ties everywhere
        levels = max_grid_levels(base, depth)
        assert np.array_equal(levels, _old_max_grid_levels(base, depth))
        n_theta, k, win = int(rng.integers(1, 9)), int(rng.integers(1, 60)), int(rng.integers(0, 40))
        rows = rng.integers(-30, h + 30, (n_theta, k)).astype(np.int32)
        cols = rng.integers(-30, w + 30, (n_theta, k)).astype(np.int32)
        prior = case % 2 == 1
        theta_factor = np.exp(-rng.random(n_theta)) if prior else np.ones(n_theta)
        inv2s2 = 0.01 if prior else 0.0
        min_sum = float(rng.integers(0, 3) * 255 * k // 8)
        args = (levels, rows, cols, win, min_sum, theta_factor, inv2s2)
        assert _branch_and_bound(*args) == _old_branch_and_bound(*args), case
