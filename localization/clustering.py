"""Pose estimate and covariance from the particles; the best cluster when the cloud has several.

As AMCL's ``pf_cluster_stats``: particles are binned in (x, y, yaw) cells (the KLD histogram:
0.5 m, 0.5 m, 10 deg), neighbouring occupied cells (26-connectivity, yaw wrapping round) form a
cluster, and each cluster gets its total weight, weighted mean (circular mean for yaw) and
covariance. The estimate is the heaviest cluster's mean. Vectorised (ndimage.label, bincount):
a few hundred clusters of a spread cloud cost no more than one.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


class Cluster(NamedTuple):
    """One hypothesis: weight (sum of its particles' weights), mean pose (3,), covariance (3, 3), count."""

    weight: float
    mean: np.ndarray  # (3,) [m, m, rad]
    cov: np.ndarray  # (3, 3)
    count: int


def weighted_stats(poses: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean (3,) (circular for yaw) and covariance (3, 3) of poses (N, 3)."""
    c = clusters(poses, weights, cell_m=np.inf)
    return c[0].mean, c[0].cov


def _labels(ix: np.ndarray, iy: np.ndarray, it: np.ndarray, n_yaw: int) -> np.ndarray:
    """Connected-component label per particle of its occupied bin (yaw wraps)."""
    grid = np.zeros((ix.max() + 1, iy.max() + 1, n_yaw + 1), dtype=bool)
    grid[ix, iy, it] = True
    grid[:, :, n_yaw] = grid[:, :, 0]  # the first yaw slice again after the last: the seam's neighbours
    labels, n = ndimage.label(grid, structure=np.ones((3, 3, 3), dtype=bool))
    a, b = labels[:, :, 0].ravel(), labels[:, :, n_yaw].ravel()
    seam = a > 0
    graph = coo_matrix((np.ones(int(seam.sum())), (a[seam], b[seam])), shape=(n + 1, n + 1))
    _, comp = connected_components(graph, directed=False)
    return comp[labels[ix, iy, it]]


def clusters(poses: np.ndarray, weights: np.ndarray, cell_m: float = 0.5, cell_rad: float = np.deg2rad(10.0)) -> list[Cluster]:
    """Clusters of the particle cloud, heaviest first (cell_m inf: one cluster of everything)."""
    if np.isinf(cell_m):
        inv, k = np.zeros(len(poses), dtype=np.int64), 1
    else:
        ix = np.floor(poses[:, 0] / cell_m).astype(np.int64)
        iy = np.floor(poses[:, 1] / cell_m).astype(np.int64)
        n_yaw = int(np.ceil(2 * np.pi / cell_rad))
        it = np.clip(np.floor((poses[:, 2] + np.pi) / cell_rad).astype(np.int64), 0, n_yaw - 1)
        lab = _labels(ix - ix.min(), iy - iy.min(), it, n_yaw)
        _, inv = np.unique(lab, return_inverse=True)
        k = int(inv.max()) + 1
    w = np.asarray(weights, dtype=float)
    wsum = np.bincount(inv, w, k)
    safe = np.maximum(wsum, 1e-300)
    mx, my = np.bincount(inv, w * poses[:, 0], k) / safe, np.bincount(inv, w * poses[:, 1], k) / safe
    myaw = np.arctan2(np.bincount(inv, w * np.sin(poses[:, 2]), k), np.bincount(inv, w * np.cos(poses[:, 2]), k))
    d = poses - np.stack([mx, my, myaw], axis=1)[inv]
    d[:, 2] = np.mod(d[:, 2] + np.pi, 2 * np.pi) - np.pi
    cov = np.empty((k, 3, 3))
    for p in range(3):
        for q in range(p, 3):
            cov[:, p, q] = cov[:, q, p] = np.bincount(inv, w * d[:, p] * d[:, q], k) / safe
    counts = np.bincount(inv, minlength=k)
    order = np.argsort(-wsum, kind="stable")
    return [Cluster(float(wsum[j]), np.array([mx[j], my[j], myaw[j]]), cov[j], int(counts[j])) for j in order]
