"""Pose estimate and covariance from the particles; the best cluster when the cloud has several.

As AMCL's ``pf_cluster_stats``: particles are binned in (x, y, yaw) cells (the KLD histogram:
0.5 m, 0.5 m, 10 deg), neighbouring occupied cells (26-connectivity, yaw wrapping round) form a
cluster, and each cluster gets its total weight, weighted mean (circular mean for yaw) and
covariance. The estimate is the heaviest cluster's mean. One numba pass bins the particles, one
flood fill labels the occupied bins, one pass sums the statistics: a spread cloud of a few hundred
clusters costs about what one does (scipy's ndimage.label plus a seam graph took 5 ms of an 8 ms
update at 5000 particles).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np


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


@numba.njit(cache=True)
def _labels(poses, cell_m, cell_rad, n_yaw):  # noqa: ANN001
    """Cluster label (N,) per particle and the number of clusters: flood fill over occupied bins."""
    n = poses.shape[0]
    ix = np.empty(n, np.int64)
    iy = np.empty(n, np.int64)
    it = np.empty(n, np.int64)
    for i in range(n):
        ix[i] = int(math.floor(poses[i, 0] / cell_m))
        iy[i] = int(math.floor(poses[i, 1] / cell_m))
        t = int(math.floor((poses[i, 2] + math.pi) / cell_rad))
        it[i] = min(max(t, 0), n_yaw - 1)
    x0, y0 = ix.min(), iy.min()
    nx, ny = ix.max() - x0 + 1, iy.max() - y0 + 1
    cell = np.full((nx, ny, n_yaw), -1, np.int32)  # bin -> cluster label (-2: occupied, not yet labelled)
    for i in range(n):
        cell[ix[i] - x0, iy[i] - y0, it[i]] = -2
    stack = np.empty((n, 3), np.int64)  # at most one entry per occupied bin
    k = 0
    for i in range(n):
        a, b, c = ix[i] - x0, iy[i] - y0, it[i]
        if cell[a, b, c] != -2:
            continue
        cell[a, b, c] = k
        stack[0, 0], stack[0, 1], stack[0, 2] = a, b, c
        top = 1
        while top > 0:
            top -= 1
            a, b, c = stack[top, 0], stack[top, 1], stack[top, 2]
            for da in range(-1, 2):
                aa = a + da
                if aa < 0 or aa >= nx:
                    continue
                for db in range(-1, 2):
                    bb = b + db
                    if bb < 0 or bb >= ny:
                        continue
                    for dc in range(-1, 2):
                        cc = c + dc
                        if cc < 0:  # yaw wraps round
                            cc += n_yaw
                        elif cc >= n_yaw:
                            cc -= n_yaw
                        if cell[aa, bb, cc] == -2:
                            cell[aa, bb, cc] = k
                            stack[top, 0], stack[top, 1], stack[top, 2] = aa, bb, cc
                            top += 1
        k += 1
    out = np.empty(n, np.int64)
    for i in range(n):
        out[i] = cell[ix[i] - x0, iy[i] - y0, it[i]]
    return out, k


@numba.njit(cache=True)
def _sums(weights, labels, k):  # noqa: ANN001
    """Weight sum and particle count per cluster."""
    wsum = np.zeros(k)
    count = np.zeros(k, np.int64)
    for i in range(labels.shape[0]):
        wsum[labels[i]] += weights[i]
        count[labels[i]] += 1
    return wsum, count


@numba.njit(cache=True)
def _moments(poses, weights, labels, slot, wsum):  # noqa: ANN001
    """Weighted mean (circular yaw) and covariance of the clusters with slot[label] >= 0, in slot order."""
    m = 0
    for j in range(slot.shape[0]):
        m = max(m, slot[j] + 1)
    sx = np.zeros(m)
    sy = np.zeros(m)
    ss = np.zeros(m)
    sc = np.zeros(m)
    ws = np.zeros(m)
    for i in range(poses.shape[0]):
        j = slot[labels[i]]
        if j < 0:
            continue
        w = weights[i]
        sx[j] += w * poses[i, 0]
        sy[j] += w * poses[i, 1]
        ss[j] += w * math.sin(poses[i, 2])
        sc[j] += w * math.cos(poses[i, 2])
    for lab in range(slot.shape[0]):
        if slot[lab] >= 0:
            ws[slot[lab]] = max(wsum[lab], 1e-300)
    mean = np.empty((m, 3))
    for j in range(m):
        mean[j, 0], mean[j, 1], mean[j, 2] = sx[j] / ws[j], sy[j] / ws[j], math.atan2(ss[j], sc[j])
    cov = np.zeros((m, 3, 3))
    d = np.empty(3)
    for i in range(poses.shape[0]):
        j = slot[labels[i]]
        if j < 0:
            continue
        w = weights[i]
        d[0], d[1] = poses[i, 0] - mean[j, 0], poses[i, 1] - mean[j, 1]
        e = poses[i, 2] - mean[j, 2]
        d[2] = e - 2 * math.pi * math.floor((e + math.pi) / (2 * math.pi))
        for p in range(3):
            for q in range(p, 3):
                cov[j, p, q] += w * d[p] * d[q]
    for j in range(m):
        for p in range(3):
            for q in range(p, 3):
                cov[j, p, q] /= ws[j]
                cov[j, q, p] = cov[j, p, q]
    return mean, cov


@numba.njit(cache=True, nogil=True)
def _best(poses, weights, cell_m, cell_rad, n_yaw):  # noqa: ANN001
    """The heaviest cluster's (weight, mean, cov, count) and the number of clusters, in one call."""
    labels, k = _labels(poses, cell_m, cell_rad, n_yaw)
    wsum, count = _sums(weights, labels, k)
    b = np.argmax(wsum)  # the first of equals, as cluster_arrays' stable sort
    slot = np.full(k, -1, np.int64)
    slot[b] = 0
    mean, cov = _moments(poses, weights, labels, slot, wsum)
    return wsum[b], mean[0], cov[0], count[b], k


def best_cluster(poses: np.ndarray, weights: np.ndarray, cell_m: float = 0.5,
                 cell_rad: float = np.deg2rad(10.0)) -> tuple[Cluster, int]:
    """(the heaviest cluster, the number of clusters): cluster_arrays(limit=1) in one compiled call
    (the filter's estimate on every update; the numpy glue between the kernels was a fifth of it)."""
    poses = np.ascontiguousarray(poses, dtype=np.float64)
    w = np.ascontiguousarray(weights, dtype=np.float64)
    wsum, mean, cov, count, k = _best(poses, w, float(cell_m), float(cell_rad), int(np.ceil(2 * np.pi / cell_rad)))
    return Cluster(float(wsum), mean, cov, int(count)), int(k)


def cluster_arrays(poses: np.ndarray, weights: np.ndarray, cell_m: float = 0.5, cell_rad: float = np.deg2rad(10.0),
                   limit: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """(weight (L,), mean (L, 3), cov (L, 3, 3), count (L,), K) of the L = min(limit, K) heaviest of the K
    clusters, heaviest first (cell_m inf: one cluster of everything)."""
    poses = np.ascontiguousarray(poses, dtype=np.float64)
    w = np.ascontiguousarray(weights, dtype=np.float64)
    if np.isinf(cell_m):
        labels, k = np.zeros(len(poses), dtype=np.int64), 1
    else:
        labels, k = _labels(poses, float(cell_m), float(cell_rad), int(np.ceil(2 * np.pi / cell_rad)))
    wsum, count = _sums(w, labels, int(k))
    order = np.argsort(-wsum, kind="stable")[: (k if limit is None else max(1, min(limit, k)))]
    slot = np.full(k, -1, dtype=np.int64)
    slot[order] = np.arange(len(order))
    mean, cov = _moments(poses, w, labels, slot, wsum)
    return wsum[order], mean, cov, count[order], int(k)


def clusters(poses: np.ndarray, weights: np.ndarray, cell_m: float = 0.5, cell_rad: float = np.deg2rad(10.0),
             limit: int | None = None) -> list[Cluster]:
    """Clusters of the particle cloud, heaviest first (cell_m inf: one cluster of everything; limit: the first few)."""
    wsum, mean, cov, count, _ = cluster_arrays(poses, weights, cell_m, cell_rad, limit)
    return [Cluster(float(wsum[j]), mean[j], cov[j], int(count[j])) for j in range(len(wsum))]
