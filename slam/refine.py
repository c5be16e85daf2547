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
def _icp(prob, sums, counts, ox, oy, res, px, py, x, y, th, tx, ty, tth, wt2, wr2, iterations,
         search_cells, occ, huber_m):  # noqa: ANN001
    h, w = prob.shape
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
                continue
            # line normal from the cell means around the match (PCA of up to 5 x 5 means)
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
            if m < 3:  # too sparse for a line: a point-to-point pull would drag along the surface
                continue
            cxx, cxy, cyy = sxx / m - (sx / m) ** 2, sxy / m - (sx / m) * (sy / m), syy / m - (sy / m) ** 2
            ang = 0.5 * math.atan2(2 * cxy, cxx - cyy)  # principal (line) direction
            nx, ny = -math.sin(ang), math.cos(ang)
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
                       occupied_probability, huber_m)
    return np.array([x, y, se2.wrap1(th)])


@numba.njit(cache=True, nogil=True)
def _normal_information(prob, sums, counts, ox, oy, res, px, py, x, y, th, search_cells, occ):  # noqa: ANN001
    """Sum of n n^T (2, 2) over the points matched to a line at pose (x, y, th), and their count."""
    h, w = prob.shape
    c, s = math.cos(th), math.sin(th)
    info = np.zeros((2, 2))
    used = 0
    for k in range(len(px)):
        qx = (x + c * px[k] - s * py[k] - ox) / res
        qy = (y + s * px[k] + c * py[k] - oy) / res
        ci, ri = int(math.floor(qx)), int(math.floor(qy))
        best, bc, br = 1e18, -1, -1
        for rr in range(max(ri - search_cells, 0), min(ri + search_cells + 1, h)):
            for cc in range(max(ci - search_cells, 0), min(ci + search_cells + 1, w)):
                if counts[rr, cc] == 0 or prob[rr, cc] < occ:
                    continue
                ax, ay = _cell_mean(sums, counts, rr, cc)
                d = (ax - qx) ** 2 + (ay - qy) ** 2
                if d < best:
                    best, bc, br = d, cc, rr
        if bc < 0:
            continue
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
            continue
        cxx, cxy, cyy = sxx / m - (sx / m) ** 2, sxy / m - (sx / m) * (sy / m), syy / m - (sy / m) ** 2
        ang = 0.5 * math.atan2(2 * cxy, cxx - cyy)
        nx, ny = -math.sin(ang), math.cos(ang)
        info[0, 0] += nx * nx
        info[0, 1] += nx * ny
        info[1, 1] += ny * ny
        used += 1
    info[1, 0] = info[0, 1]
    return info, used


def normal_information(grid, points: np.ndarray, pose: np.ndarray, search_cells: int = 2,  # noqa: ANN001
                       occupied_probability: float = 0.5) -> tuple[np.ndarray, int]:
    """How well the scan pins down each translation direction at ``pose`` (grid frame).

    Returns (sum over matched points of n n^T (2, 2), number of matched points), n the unit normal of
    the surface the point lies on (the refinement's lines). Its eigenvalue along a direction counts
    the points that constrain it: about 0 along a featureless corridor's axis (Censi 2007's Fisher
    information of point-to-line matching, without the noise scale).
    """
    if len(points) == 0 or grid.prob.size == 0:
        return np.zeros((2, 2)), 0
    pts = np.asarray(points, dtype=np.float64)
    info, used = _normal_information(grid.prob, grid.sums, grid.counts, float(grid.origin[0]), float(grid.origin[1]),
                                     float(grid.resolution), np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]),
                                     float(pose[0]), float(pose[1]), float(pose[2]), search_cells, occupied_probability)
    return info, int(used)
