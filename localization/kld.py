"""KLD-sampling: how many particles the current spread needs (Fox, "Adapting the sample size in
particle filters through KLD-sampling", IJRR 2003), as AMCL's ``pf_resample_limit``.

With k occupied histogram bins, n = (k - 1) / (2 err) * (1 - 2 / (9 (k - 1)) + sqrt(2 / (9 (k - 1))) z)^3
samples bound the KL divergence between the sample-based and the true posterior by ``err`` with
probability 1 - p, z = ``pf_z`` being the upper standard-normal quantile of p (AMCL and Nav2 use the
parameter as z itself: their default 0.99 is z, i.e. p = 0.16, not the probability 0.99). Resampling draws particles one at a
time (low-variance order, shuffled) until n reaches the bound for the bins seen so far, clamped to
[min_particles, max_particles].
"""

from __future__ import annotations

import math

import numba
import numpy as np

DENSE_BINS_MAX = 1 << 24  # a candidate cloud whose bounding box has more histogram bins is counted by sorting


def kld_bound(k: np.ndarray | int, pf_err: float, pf_z: float) -> np.ndarray:
    """Sample count bound for ``k`` occupied bins (vectorised over k)."""
    k = np.asarray(k, dtype=float)
    z = float(pf_z)
    km1 = np.maximum(k - 1.0, 1.0)
    b = 2.0 / (9.0 * km1)
    n = km1 / (2.0 * pf_err) * (1.0 - b + np.sqrt(b) * z) ** 3
    return np.where(k <= 1, np.inf, n)  # one bin says nothing yet (AMCL: max_samples)


def bin_keys(poses: np.ndarray, cell_m: float, cell_rad: float) -> np.ndarray:
    """One int64 key per pose (N, 3) for its (x, y, yaw) histogram bin."""
    ix = np.floor(poses[:, 0] / cell_m).astype(np.int64) + (1 << 20)
    iy = np.floor(poses[:, 1] / cell_m).astype(np.int64) + (1 << 20)
    it = np.floor((poses[:, 2] + np.pi) / cell_rad).astype(np.int64)
    return (ix << 42) | (iy << 21) | it


def kld_count(candidates: np.ndarray, cell_m: float, cell_rad: float, pf_err: float, pf_z: float,
              min_particles: int, max_particles: int) -> int:
    """How many of ``candidates`` (M, 3, in draw order) KLD-sampling keeps, in [min, min(max, M)]."""
    poses = np.ascontiguousarray(candidates, dtype=np.float64)
    if len(poses) == 0:
        return 0
    n = _kld_count_dense(poses, float(cell_m), float(cell_rad), float(pf_err), float(pf_z), int(min_particles),
                         int(max_particles), DENSE_BINS_MAX)
    return n if n > 0 else kld_count_sorted(poses, cell_m, cell_rad, pf_err, pf_z, min_particles, max_particles)


def kld_count_sorted(candidates: np.ndarray, cell_m: float, cell_rad: float, pf_err: float, pf_z: float,
                     min_particles: int, max_particles: int) -> int:
    """kld_count by sorting the bin keys (any spread; the dense kernel's reference)."""
    m = len(candidates)
    keys = bin_keys(candidates, cell_m, cell_rad)
    _, first = np.unique(keys, return_index=True)
    new_bin = np.zeros(m, dtype=bool)
    new_bin[first] = True
    k = np.cumsum(new_bin)  # occupied bins among the first n + 1 draws
    n = np.arange(1, m + 1)
    enough = n >= np.clip(kld_bound(k, pf_err, pf_z), min_particles, max_particles)
    return int(np.argmax(enough)) + 1 if enough.any() else m


@numba.njit(cache=True, nogil=True)
def _kld_count_dense(poses, cell_m, cell_rad, pf_err, pf_z, min_particles, max_particles, max_bins):  # noqa: ANN001
    """kld_count with the occupied bins marked in a dense array over the candidates' bounding box (one
    pass, no sort: np.unique's sort was 0.5 ms of a 5000-particle update); 0 when the box exceeds max_bins."""
    m = poses.shape[0]
    ix = np.empty(m, np.int64)
    iy = np.empty(m, np.int64)
    it = np.empty(m, np.int64)
    for i in range(m):  # bin_keys' bins
        ix[i] = int(math.floor(poses[i, 0] / cell_m))
        iy[i] = int(math.floor(poses[i, 1] / cell_m))
        it[i] = int(math.floor((poses[i, 2] + np.pi) / cell_rad))
    x0, y0, t0 = ix.min(), iy.min(), it.min()
    nx, ny, nt = ix.max() - x0 + 1, iy.max() - y0 + 1, it.max() - t0 + 1
    if nx * ny * nt > max_bins:
        return 0
    seen = np.zeros(nx * ny * nt, np.bool_)
    k = 0
    lo, hi = float(min_particles), float(max_particles)
    for i in range(m):
        b = ((ix[i] - x0) * ny + (iy[i] - y0)) * nt + (it[i] - t0)
        if not seen[b]:
            seen[b] = True
            k += 1
        if k <= 1:  # kld_bound: one bin says nothing yet (inf, clipped to max)
            bound = hi
        else:
            km1 = k - 1.0
            c = 2.0 / (9.0 * km1)
            bound = min(max(km1 / (2.0 * pf_err) * (1.0 - c + math.sqrt(c) * pf_z) ** 3, lo), hi)
        if i + 1 >= bound:
            return i + 1
    return m
