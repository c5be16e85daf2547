"""Pose estimate and covariance from the particles; the best cluster when the cloud has several.

As AMCL's ``pf_cluster_stats``: particles are binned in (x, y, yaw) cells (the KLD histogram:
0.5 m, 0.5 m, 10 deg), neighbouring occupied cells (26-connectivity, yaw wrapping round) form a
cluster, and each cluster gets its total weight, weighted mean (circular mean for yaw) and
covariance. The estimate is the heaviest cluster's mean.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import ndimage


class Cluster(NamedTuple):
    """One hypothesis: weight (sum of its particles' weights), mean pose (3,), covariance (3, 3), count."""

    weight: float
    mean: np.ndarray  # (3,) [m, m, rad]
    cov: np.ndarray  # (3, 3)
    count: int


def weighted_stats(poses: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean (3,) (circular for yaw) and covariance (3, 3) of poses (N, 3)."""
    w = weights / max(float(weights.sum()), 1e-300)
    mean_xy = w @ poses[:, :2]
    yaw = float(np.arctan2(w @ np.sin(poses[:, 2]), w @ np.cos(poses[:, 2])))
    d = poses - np.array([mean_xy[0], mean_xy[1], yaw])
    d[:, 2] = np.mod(d[:, 2] + np.pi, 2 * np.pi) - np.pi
    cov = (d * w[:, None]).T @ d
    return np.array([mean_xy[0], mean_xy[1], yaw]), cov


def clusters(poses: np.ndarray, weights: np.ndarray, cell_m: float = 0.5, cell_rad: float = np.deg2rad(10.0)) -> list[Cluster]:
    """Clusters of the particle cloud, heaviest first."""
    ix = np.floor(poses[:, 0] / cell_m).astype(np.int64)
    iy = np.floor(poses[:, 1] / cell_m).astype(np.int64)
    n_yaw = int(np.ceil(2 * np.pi / cell_rad))
    it = np.minimum(np.floor((poses[:, 2] + np.pi) / cell_rad).astype(np.int64), n_yaw - 1)
    ix -= ix.min()
    iy -= iy.min()
    grid = np.zeros((ix.max() + 1, iy.max() + 1, n_yaw), dtype=bool)
    grid[ix, iy, it] = True
    labels, n = ndimage.label(grid, structure=np.ones((3, 3, 3), dtype=bool))
    # yaw wraps: merge labels that touch across the -pi / pi seam
    if n > 1 and n_yaw > 2:
        parent = np.arange(n + 1)

        def find(a: int) -> int:
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        first = np.pad(labels[:, :, 0], 1)
        last = np.pad(labels[:, :, -1], 1)
        h, w = labels.shape[:2]
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                b = last[1 + dx:1 + dx + h, 1 + dy:1 + dy + w]
                a = first[1:-1, 1:-1]
                both = (a > 0) & (b > 0)
                for la, lb in set(zip(a[both].tolist(), b[both].tolist())):
                    parent[find(la)] = find(lb)
        labels = np.array([find(v) for v in range(n + 1)])[labels]
    lab = labels[ix, iy, it]
    out = []
    for c in np.unique(lab):
        m = lab == c
        mean, cov = weighted_stats(poses[m], weights[m])
        out.append(Cluster(float(weights[m].sum()), mean, cov, int(m.sum())))
    out.sort(key=lambda cl: -cl.weight)
    return out
