"""Low-variance (systematic) resampling and the effective sample size that decides when to do it.

Thrun et al., "Probabilistic Robotics", table 4.4: one random offset, n evenly spaced pointers into
the cumulative weights; O(n), and it keeps the particle set unchanged when the weights are equal.
Resampling only when N_eff = 1 / sum w^2 drops (Doucet et al. 2000) spares the diversity a
resampling step destroys when the weights carry little information.
"""

from __future__ import annotations

import numba
import numpy as np


def effective_sample_size(weights: np.ndarray) -> float:
    """1 / sum w^2 of normalised weights (N,)."""
    return float(1.0 / np.sum(np.square(weights)))


def low_variance_indices(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` indices drawn with probability ``weights`` (N,, normalised), systematic pointers."""
    cdf = np.cumsum(weights)
    cdf[-1] = 1.0
    return _systematic(cdf, rng.random(), int(n))


@numba.njit(cache=True, nogil=True)
def _systematic(cdf, offset, n):  # noqa: ANN001
    """searchsorted(cdf, (offset + arange(n)) / n, side="right"), clipped to the last index, as one
    merge of the sorted pointers into the cdf: O(N + n) instead of n binary searches."""
    out = np.empty(n, np.int64)
    last = cdf.shape[0] - 1
    j = 0
    for i in range(n):
        p = (offset + i) / n
        while j <= last and cdf[j] <= p:
            j += 1
        out[i] = min(j, last)
    return out
