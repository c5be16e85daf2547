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

import numpy as np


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
    m = len(candidates)
    keys = bin_keys(candidates, cell_m, cell_rad)
    _, first = np.unique(keys, return_index=True)
    new_bin = np.zeros(m, dtype=bool)
    new_bin[first] = True
    k = np.cumsum(new_bin)  # occupied bins among the first n + 1 draws
    n = np.arange(1, m + 1)
    enough = n >= np.clip(kld_bound(k, pf_err, pf_z), min_particles, max_particles)
    return int(np.argmax(enough)) + 1 if enough.any() else m
