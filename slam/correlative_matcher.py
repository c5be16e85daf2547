"""Real-time correlative scan matching with exact branch-and-bound over precomputed max-grids.

Olson, "Real-time correlative scan matching", ICRA 2009, and Hess et al., "Real-time loop closure
in 2D LIDAR SLAM", ICRA 2016 (Cartographer, sec. V). The score of a pose is the mean probability of
the grid cells its scan points fall into. Level d of the precomputation stores, per cell, the max of
the 2^d x 2^d block starting there, so the level-d score of a translation (dr, dc) bounds the score
of every translation in [dr, dr + 2^d) x [dc, dc + 2^d). Depth-first best-first search over
(theta, dr, dc) with these bounds finds the same optimum as brute force, visiting a fraction of it.
Grids are uint8 (probability * 255), as Cartographer stores its precomputation grids.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np


class MatchResult(NamedTuple):
    """Best pose found in the grid frame, its score (mean probability 0..1) and whether it beat min_score."""

    pose: np.ndarray  # (3,) [m, m, rad]
    score: float
    found: bool


def to_uint8(prob: np.ndarray) -> np.ndarray:
    """Probability grid (H, W) float in [0, 1] -> uint8 (H, W): round(p * 255), ties to even.

    float32 grids go through a numba pass in float32 (what numpy's clip, * 255.0 and round do to a float32
    array, without their three temporaries); other dtypes through numpy.
    """
    prob = np.asarray(prob)
    if prob.dtype != np.float32 or prob.ndim != 2:
        return np.round(np.clip(prob, 0.0, 1.0) * 255.0).astype(np.uint8)
    out = np.empty(prob.shape, dtype=np.uint8)
    _to_uint8(prob, out)
    return out


@numba.njit(cache=True, nogil=True)
def _to_uint8(prob, out):  # noqa: ANN001
    h, w = prob.shape
    lo, hi, scale = np.float32(0.0), np.float32(1.0), np.float32(255.0)
    for r in range(h):
        for c in range(w):
            out[r, c] = np.uint8(np.rint(min(max(prob[r, c], lo), hi) * scale))


def max_grid_levels(base: np.ndarray, depth: int) -> np.ndarray:
    """Precomputation grids (depth + 1, H, W) uint8: level d = max over the 2^d block at each cell.

    The block is clipped at the grid's top/right edge. Level d is the max of four cells of level d - 1
    (2^(d-1) apart), in one numba pass per level without the temporaries of a numpy version.
    """
    h, w = base.shape
    levels = np.empty((depth + 1, h, w), dtype=np.uint8)
    levels[0] = base
    _max_levels(levels)
    return levels


@numba.njit(cache=True, nogil=True)
def _max_levels(levels):  # noqa: ANN001
    _, h, w = levels.shape
    row = np.empty(w, np.uint8)
    for d in range(1, levels.shape[0]):
        s = 1 << (d - 1)
        prev, cur = levels[d - 1], levels[d]
        for r in range(h):
            a = prev[r]
            if r + s < h:  # max with the row s above, then with the cell s to the right (clipped at the edges)
                b = prev[r + s]
                for c in range(w):
                    row[c] = max(a[c], b[c])
            else:
                row[:] = a
            out = cur[r]
            for c in range(w - s):
                out[c] = max(row[c], row[c + s])
            for c in range(max(w - s, 0), w):
                out[c] = row[c]


def angular_step(points: np.ndarray, resolution_m: float, max_range_m: float = 10.0) -> float:
    """Rotation step that moves the farthest point (at most max_range_m away) by one cell [rad].

    Olson 2009 / Cartographer use the farthest point; the few beyond the cap then move by a little
    more than a cell per step, which the continuous refinement absorbs, at a fraction of the cost.
    """
    r2 = float(np.max(points[:, 0] ** 2 + points[:, 1] ** 2)) if len(points) else 1.0
    r_max = min(max(math.sqrt(r2), 3.0 * resolution_m), max_range_m)
    return math.acos(1.0 - resolution_m**2 / (2.0 * r_max**2))


@numba.njit(cache=True, nogil=True)
def _discretize(px, py, x, y, thetas, ox, oy, res):  # noqa: ANN001
    rows = np.empty((len(thetas), len(px)), np.int32)
    cols = np.empty((len(thetas), len(px)), np.int32)
    for t in range(len(thetas)):
        c, s = math.cos(thetas[t]), math.sin(thetas[t])
        for k in range(len(px)):
            cols[t, k] = int(math.floor((x + c * px[k] - s * py[k] - ox) / res))
            rows[t, k] = int(math.floor((y + s * px[k] + c * py[k] - oy) / res))
    return rows, cols


def discretize_scans(points: np.ndarray, pose: np.ndarray, thetas: np.ndarray, origin: np.ndarray,
                     resolution_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell indices (T, K) row and col of ``points`` (K, 2) at (pose x, pose y, each theta)."""
    pts = np.asarray(points, dtype=np.float64)
    return _discretize(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), float(pose[0]),
                       float(pose[1]), np.asarray(thetas, dtype=np.float64), float(origin[0]), float(origin[1]),
                       float(resolution_m))


@numba.njit(cache=True, nogil=True)
def _score(level, width, rows, cols, dr, dc):  # noqa: ANN001
    h, w = level.shape
    s = 0
    for k in range(len(rows)):
        r, c = rows[k] + dr, cols[k] + dc
        if r >= h or c >= w or r + width <= 0 or c + width <= 0:
            continue
        s += level[max(r, 0), max(c, 0)]
    return s


@numba.njit(cache=True, nogil=True)
def _prior_factor(dr, dc, width, inv2s2):  # noqa: ANN001
    """Largest motion-prior factor exp(-d^2 / 2 sigma^2) over translations [dr, dr + width) x [dc, dc + width)."""
    if inv2s2 == 0.0:
        return 1.0
    r = 0 if dr <= 0 <= dr + width - 1 else min(abs(dr), abs(dr + width - 1))
    c = 0 if dc <= 0 <= dc + width - 1 else min(abs(dc), abs(dc + width - 1))
    return math.exp(-inv2s2 * (r * r + c * c))


@numba.njit(cache=True, nogil=True)
def _score_top(level, width, rows, cols, win, side, out):  # noqa: ANN001
    """_score of all side x side top translations (-win + i width, -win + j width) in one pass over the points.

    Each point's row and its bounds test are shared by the whole row of translations; sums are integers,
    so the result is the same as side^2 calls of _score.
    """
    h, w = level.shape
    for i in range(side * side):
        out[i] = 0
    for k in range(len(rows)):
        for i in range(side):
            r = rows[k] - win + i * width
            if r >= h or r + width <= 0:
                continue
            rr = max(r, 0)
            for j in range(side):
                c = cols[k] - win + j * width
                if c >= w or c + width <= 0:
                    continue
                out[i * side + j] += level[rr, max(c, 0)]


@numba.njit(cache=True, nogil=True)
def _score_children(level, half, rows, cols, dr, dc, out):  # noqa: ANN001
    """_score of the four children (dr + a half, dc + b half), a, b in {0, 1}, in one pass: out[2 a + b].

    One pass over the points with four independent reads each instead of four passes (the branch-and-bound
    spends most of its time here); integer sums, so the same values as four _score calls.
    """
    h, w = level.shape
    s00, s01, s10, s11 = 0, 0, 0, 0
    for k in range(len(rows)):
        r0, c0 = rows[k] + dr, cols[k] + dc
        r1, c1 = r0 + half, c0 + half
        in_c0 = c0 < w and c0 + half > 0
        in_c1 = c1 < w and c1 + half > 0
        if r0 < h and r0 + half > 0:
            rr = max(r0, 0)
            if in_c0:
                s00 += level[rr, max(c0, 0)]
            if in_c1:
                s01 += level[rr, max(c1, 0)]
        if r1 < h and r1 + half > 0:
            rr = max(r1, 0)
            if in_c0:
                s10 += level[rr, max(c0, 0)]
            if in_c1:
                s11 += level[rr, max(c1, 0)]
    out[0], out[1], out[2], out[3] = s00, s01, s10, s11


@numba.njit(cache=True, nogil=True)
def _branch_and_bound(levels, rows, cols, win, min_sum, theta_factor, inv2s2):  # noqa: ANN001
    depth = levels.shape[0] - 1
    n_theta = rows.shape[0]
    top = 1 << depth
    side = (2 * win) // top + 1
    cap = n_theta * side * side + 8 * (depth + 2)
    st_t = np.empty(cap, np.int64)
    st_r = np.empty(cap, np.int64)
    st_c = np.empty(cap, np.int64)
    st_d = np.empty(cap, np.int64)
    st_s = np.empty(cap, np.float64)
    n = 0
    tops = np.empty(side * side, np.int64)
    for t in range(n_theta):
        _score_top(levels[depth], top, rows[t], cols[t], win, side, tops)
        for i in range(side):
            for j in range(side):
                dr, dc = -win + i * top, -win + j * top
                s = tops[i * side + j] * theta_factor[t] * _prior_factor(dr, dc, top, inv2s2)
                if s > min_sum:
                    st_t[n], st_r[n], st_c[n], st_d[n], st_s[n] = t, dr, dc, depth, s
                    n += 1
    order = np.argsort(st_s[:n], kind="mergesort")
    st_t[:n], st_r[:n], st_c[:n], st_d[:n], st_s[:n] = st_t[order], st_r[order], st_c[order], st_d[order], st_s[order]
    best_s, best_t, best_r, best_c = min_sum, -1, 0, 0
    ct = np.empty(4, np.int64)
    cr = np.empty(4, np.int64)
    cc = np.empty(4, np.int64)
    cs = np.empty(4, np.float64)
    sums = np.empty(4, np.int64)
    while n > 0:
        n -= 1
        t, dr, dc, d, s = st_t[n], st_r[n], st_c[n], st_d[n], st_s[n]
        if s <= best_s:
            continue
        if d == 0:
            best_s, best_t, best_r, best_c = s, t, dr, dc
            continue
        half = 1 << (d - 1)
        _score_children(levels[d - 1], half, rows[t], cols[t], dr, dc, sums)
        m = 0
        for a in range(2):
            for b in range(2):
                r2, c2 = dr + a * half, dc + b * half
                if r2 > win or c2 > win:
                    continue
                s2 = sums[2 * a + b] * theta_factor[t] * _prior_factor(r2, c2, half, inv2s2)
                if s2 > best_s:
                    k = m  # insertion sort, ascending, so the best child is popped first
                    while k > 0 and cs[k - 1] > s2:
                        ct[k], cr[k], cc[k], cs[k] = ct[k - 1], cr[k - 1], cc[k - 1], cs[k - 1]
                        k -= 1
                    ct[k], cr[k], cc[k], cs[k] = t, r2, c2, s2
                    m += 1
        for k in range(m):
            st_t[n], st_r[n], st_c[n], st_d[n], st_s[n] = ct[k], cr[k], cc[k], d - 1, cs[k]
            n += 1
    return best_t, best_r, best_c, best_s


@numba.njit(cache=True, nogil=True)
def _mean_probability(prob, px, py, x, y, th, ox, oy, res):  # noqa: ANN001
    h, w = prob.shape
    c, s = math.cos(th), math.sin(th)
    total = 0.0
    for k in range(len(px)):
        col = int(math.floor((x + c * px[k] - s * py[k] - ox) / res))
        row = int(math.floor((y + s * px[k] + c * py[k] - oy) / res))
        if 0 <= row < h and 0 <= col < w:
            total += prob[row, col]
    return total / max(len(px), 1)


def score_pose(prob: np.ndarray, origin: np.ndarray, resolution_m: float, points: np.ndarray, pose: np.ndarray) -> float:
    """Correlative score (mean cell probability, 0..1) of ``points`` (K, 2) at one ``pose`` (3,)."""
    pts = np.asarray(points, dtype=np.float64)
    return float(_mean_probability(prob, np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]),
                                   float(pose[0]), float(pose[1]), float(pose[2]), float(origin[0]),
                                   float(origin[1]), float(resolution_m)))


@numba.njit(cache=True, nogil=True)
def score_window(level0, rows, cols, win):  # noqa: ANN001
    """Brute-force scores (2 win + 1, 2 win + 1) over translations at one rotation (for debugging/tests)."""
    out = np.zeros((2 * win + 1, 2 * win + 1))
    for i in range(2 * win + 1):
        for j in range(2 * win + 1):
            out[i, j] = _score(level0, 1, rows, cols, i - win, j - win)
    return out / (255.0 * max(len(rows), 1))


def match(levels: np.ndarray, origin: np.ndarray, resolution_m: float, points: np.ndarray,
          initial_pose: np.ndarray, linear_window_m: float, angular_window_rad: float,
          min_score: float = 0.0, prior_sigma_m: float = np.inf, prior_sigma_rad: float = np.inf) -> MatchResult:
    """Best pose of ``points`` (K, 2, sensor frame) in the grid within the search window.

    levels: max_grid_levels() of the grid (uint8); origin (2,) of cell (0, 0) [m]; initial_pose (3,)
    in the grid frame. The optimum is exact on the (theta, x, y) lattice of the window. With finite
    prior sigmas the score is multiplied by the Gaussian motion prior exp(-d^2/2s^2) around initial_pose
    (Olson 2009's motion model term), which picks the candidate nearest the prediction in a corridor.
    """
    initial_pose = np.asarray(initial_pose, dtype=float)
    if len(points) == 0:
        return MatchResult(initial_pose.copy(), 0.0, False)
    step = angular_step(points, resolution_m)
    n = int(math.ceil(angular_window_rad / step)) if angular_window_rad > 0 else 0
    thetas = initial_pose[2] + step * np.arange(-n, n + 1)
    rows, cols = discretize_scans(points, initial_pose, thetas, origin, resolution_m)
    win = int(math.ceil(linear_window_m / resolution_m))
    min_sum = int(math.floor(min_score * 255.0 * len(points)))
    dth = thetas - initial_pose[2]
    theta_factor = np.exp(-0.5 * (dth / prior_sigma_rad) ** 2) if np.isfinite(prior_sigma_rad) else np.ones(len(thetas))
    inv2s2 = 0.5 * (resolution_m / prior_sigma_m) ** 2 if np.isfinite(prior_sigma_m) else 0.0
    t, dr, dc, s = _branch_and_bound(levels, rows, cols, win, float(min_sum), theta_factor, inv2s2)
    if t < 0:
        return MatchResult(initial_pose.copy(), 0.0, False)
    pose = np.array([initial_pose[0] + dc * resolution_m, initial_pose[1] + dr * resolution_m, thetas[t]])
    return MatchResult(pose, s / (255.0 * len(points)), True)
