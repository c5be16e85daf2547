"""Continuous refinement: point-to-line ICP against a submap's per-cell mean end points.

The correlative matcher's optimum lies on a lattice (one cell, one angular step); this moves it to
the continuous optimum. Grid interpolation (Hector, Cartographer's Ceres matcher) pulls points to
cell centres, a bias of up to half a cell on axis-aligned walls; here each occupied cell keeps the
mean of the end points that fell into it (probability_grid.py), so the model is the surface itself.
Per iteration and scan point q: nearest occupied cell mean m within ``search_cells``; the line
normal n from the cell means in the 5 x 5 cells around m (PCA, points with fewer than 3 are skipped; Censi's PLICP, ICRA 2008); residual n . (q - m) with
a Huber weight. Gauss-Newton on (1/K) sum w r^2 + w_t^2 |t - t_prior|^2 + w_r^2 (theta - theta_prior)^2:
the prior (the motion prediction) keeps degenerate scenes (a corridor) where they were predicted.
"""

from __future__ import annotations

import math

import numba
import numpy as np

import se2


@numba.njit(cache=True, nogil=True)
def _cell_mean(sums, counts, r, c):  # noqa: ANN001
    n = counts[r, c]
    return c + sums[r, c, 0] / n, r + sums[r, c, 1] / n


@numba.njit(cache=True, nogil=True)
def _nearest_line(prob, sums, counts, qx, qy, search_cells, occ, stamp, line_nx, line_ny, version):  # noqa: ANN001
    """The surface near (qx, qy) [cells]: (found, mean x, mean y, normal x, normal y) [cells].

    Nearest occupied cell mean within ``search_cells``, the line normal from the PCA of the occupied
    cell means in the 5 x 5 cells around it (too sparse, fewer than 3: not found; a point-to-point
    pull would drag along the surface). Shared by the refinement and the information below.
    version > 0: the normal depends only on the cell and the grid, so it is kept per cell in
    (stamp, line_nx, line_ny) (the grid's line_cache; valid while stamp == version, NaN = too sparse)
    and computed once per grid version, not once per point and ICP iteration: the same values.
    """
    h, w = prob.shape
    ci, ri = int(math.floor(qx)), int(math.floor(qy))
    best, bc, br, mx, my = 1e18, -1, -1, 0.0, 0.0
    for rr in range(max(ri - search_cells, 0), min(ri + search_cells + 1, h)):
        for cc in range(max(ci - search_cells, 0), min(ci + search_cells + 1, w)):
            if counts[rr, cc] == 0 or prob[rr, cc] < occ:
                continue
            ax, ay = _cell_mean(sums, counts, rr, cc)
            d = (ax - qx) ** 2 + (ay - qy) ** 2
            if d < best:
                best, bc, br, mx, my = d, cc, rr, ax, ay
    if bc < 0:
        return False, 0.0, 0.0, 0.0, 0.0
    if version > 0 and stamp[br, bc] == version:
        nx = line_nx[br, bc]
        if nx != nx:
            return False, 0.0, 0.0, 0.0, 0.0
        return True, mx, my, nx, line_ny[br, bc]
    sx, sy, sxx, sxy, syy, m = 0.0, 0.0, 0.0, 0.0, 0.0, 0
    for rr in range(max(br - 2, 0), min(br + 3, h)):
        for cc in range(max(bc - 2, 0), min(bc + 3, w)):
            if counts[rr, cc] == 0 or prob[rr, cc] < occ:
                continue
            ax, ay = _cell_mean(sums, counts, rr, cc)
            sx += ax
            sy += ay
            sxx += ax * ax
            sxy += ax * ay
            syy += ay * ay
            m += 1
    if m < 3:
        if version > 0:
            stamp[br, bc], line_nx[br, bc] = version, np.nan
        return False, 0.0, 0.0, 0.0, 0.0
    cxx, cxy, cyy = sxx / m - (sx / m) ** 2, sxy / m - (sx / m) * (sy / m), syy / m - (sy / m) ** 2
    ang = 0.5 * math.atan2(2 * cxy, cxx - cyy)  # principal (line) direction
    nx, ny = -math.sin(ang), math.cos(ang)
    if version > 0:
        stamp[br, bc], line_nx[br, bc], line_ny[br, bc] = version, nx, ny
    return True, mx, my, nx, ny


_NO_CACHE = (np.zeros((1, 1), np.int32), np.zeros((1, 1)), np.zeros((1, 1)), 0)


def _line_cache(grid, occupied_probability: float) -> tuple:  # noqa: ANN001
    """(stamp, line_nx, line_ny, version) of a grid that keeps per-cell line normals (ProbabilityGrid.line_cache
    while it grows), else a stand-in with version 0 (computed every time)."""
    get = getattr(grid, "line_cache", None)
    cache = get(occupied_probability) if get is not None else None
    return _NO_CACHE if cache is None else cache


@numba.njit(cache=True, nogil=True)
def _icp(prob, sums, counts, ox, oy, res, px, py, x, y, th, tx, ty, tth, wt2, wr2, iterations,
         search_cells, occ, huber_m, stamp, line_nx, line_ny, version):  # noqa: ANN001
    hub = huber_m / res
    n_used = 0
    for _it in range(iterations):
        hess = np.zeros((3, 3))
        grad = np.zeros(3)
        c, s = math.cos(th), math.sin(th)
        n_used = 0
        for k in range(len(px)):
            qx = (x + c * px[k] - s * py[k] - ox) / res  # in cells
            qy = (y + s * px[k] + c * py[k] - oy) / res
            ok, mx, my, nx, ny = _nearest_line(prob, sums, counts, qx, qy, search_cells, occ, stamp, line_nx, line_ny,
                                               version)
            if not ok:
                continue
            r = nx * (qx - mx) + ny * (qy - my)  # [cells]
            wgt = 1.0 if abs(r) <= hub else hub / abs(r)
            dqx, dqy = (-s * px[k] - c * py[k]) / res, (c * px[k] - s * py[k]) / res
            j0, j1, j2 = nx / res, ny / res, nx * dqx + ny * dqy
            jac = (j0, j1, j2)
            for p in range(3):
                grad[p] += wgt * jac[p] * r
                for q in range(3):
                    hess[p, q] += wgt * jac[p] * jac[q]
            n_used += 1
        if n_used < 3:
            break
        hess /= n_used
        grad /= n_used
        dth = math.atan2(math.sin(th - tth), math.cos(th - tth))
        grad[0] += wt2 * (x - tx)
        grad[1] += wt2 * (y - ty)
        grad[2] += wr2 * dth
        hess[0, 0] += wt2 + 1e-9
        hess[1, 1] += wt2 + 1e-9
        hess[2, 2] += wr2 + 1e-9
        dx = -np.linalg.solve(hess, grad)
        x, y, th = x + dx[0], y + dx[1], th + dx[2]
        if abs(dx[0]) < 1e-5 and abs(dx[1]) < 1e-5 and abs(dx[2]) < 1e-5:
            break
    return x, y, th, n_used


def refine_pose(grid, points: np.ndarray, initial_pose: np.ndarray, prior_pose: np.ndarray | None = None,  # noqa: ANN001
                translation_weight: float = 0.1, rotation_weight: float = 0.1, iterations: int = 10,
                search_cells: int = 2, occupied_probability: float = 0.5, huber_m: float = 0.05) -> np.ndarray:
    """Refined pose (3,) of ``points`` (K, 2, sensor frame) in the frame of ``grid`` (a ProbabilityGrid).

    initial_pose: start (the correlative optimum); prior_pose: pull target (default: initial_pose);
    weights in residual units (m of point-to-line distance per m / per rad of prior deviation).
    """
    initial_pose = np.asarray(initial_pose, dtype=float)
    prior = initial_pose if prior_pose is None else np.asarray(prior_pose, dtype=float)
    if len(points) == 0 or grid.prob.size == 0:
        return initial_pose.copy()
    pts = np.asarray(points, dtype=np.float64)
    x, y, th, _ = _icp(grid.prob, grid.sums, grid.counts, float(grid.origin[0]), float(grid.origin[1]),
                       float(grid.resolution), np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]),
                       float(initial_pose[0]), float(initial_pose[1]), float(initial_pose[2]),
                       float(prior[0]), float(prior[1]), float(prior[2]),
                       translation_weight**2, rotation_weight**2, iterations, search_cells,
                       occupied_probability, huber_m, *_line_cache(grid, occupied_probability))
    return np.array([x, y, se2.wrap1(th)])


@numba.njit(cache=True, nogil=True)
def _information(prob, sums, counts, ox, oy, res, px, py, x, y, th, search_cells, occ, stamp, line_nx,  # noqa: ANN001
                 line_ny, version):
    """Sum of J^T J (3, 3) over the points matched to a line at pose (x, y, th), J = d(n . q)/d(x, y, theta)
    [m, m, rad], and their count."""
    c, s = math.cos(th), math.sin(th)
    info = np.zeros((3, 3))
    used = 0
    for k in range(len(px)):
        qx = (x + c * px[k] - s * py[k] - ox) / res
        qy = (y + s * px[k] + c * py[k] - oy) / res
        ok, _mx, _my, nx, ny = _nearest_line(prob, sums, counts, qx, qy, search_cells, occ, stamp, line_nx, line_ny,
                                             version)
        if not ok:
            continue
        jac = (nx, ny, nx * (-s * px[k] - c * py[k]) + ny * (c * px[k] - s * py[k]))
        for p in range(3):
            for q in range(3):
                info[p, q] += jac[p] * jac[q]
        used += 1
    return info, used


def match_information(grid, points: np.ndarray, pose: np.ndarray, search_cells: int = 2,  # noqa: ANN001
                      occupied_probability: float = 0.5) -> tuple[np.ndarray, int]:
    """How well the scan pins down the pose at ``pose`` (grid frame): sum of J^T J (3, 3) and the point count.

    J (1, 3) is the derivative of a point's point-to-line residual by (x [m], y [m], theta [rad]) with
    n the unit normal of the surface it lies on (the refinement's lines); divided by a point noise
    variance it is the match's information (Censi 2007, the Fisher information of point-to-line
    matching). Its (x, y) block counts the points that constrain each direction: about 0 along a
    featureless corridor's axis.
    """
    if len(points) == 0 or grid.prob.size == 0:
        return np.zeros((3, 3)), 0
    pts = np.asarray(points, dtype=np.float64)
    info, used = _information(grid.prob, grid.sums, grid.counts, float(grid.origin[0]), float(grid.origin[1]),
                              float(grid.resolution), np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]),
                              float(pose[0]), float(pose[1]), float(pose[2]), search_cells, occupied_probability,
                              *_line_cache(grid, occupied_probability))
    return info, int(used)


def normal_information(grid, points: np.ndarray, pose: np.ndarray, search_cells: int = 2,  # noqa: ANN001
                       occupied_probability: float = 0.5) -> tuple[np.ndarray, int]:
    """The translation block (2, 2) of match_information: sum of n n^T over the matched points, and their count."""
    info, used = match_information(grid, points, pose, search_cells, occupied_probability)
    return info[:2, :2].copy(), used
