"""Low-variance (systematic) resampling and the effective sample size that decides when to do it.

Thrun et al., "Probabilistic Robotics", table 4.4: one random offset, n evenly spaced pointers into
the cumulative weights; O(n), and it keeps the particle set unchanged when the weights are equal.
Resampling only when N_eff = 1 / sum w^2 drops (Doucet et al. 2000) spares the diversity a
resampling step destroys when the weights carry little information.
"""

from __future__ import annotations

import numpy as np


def effective_sample_size(weights: np.ndarray) -> float:
    """1 / sum w^2 of normalised weights (N,)."""
    return float(1.0 / np.sum(np.square(weights)))


def low_variance_indices(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` indices drawn with probability ``weights`` (N,, normalised), systematic pointers."""
    cdf = np.cumsum(weights)
    cdf[-1] = 1.0
    pointers = (rng.random() + np.arange(n)) / n
    return np.minimum(np.searchsorted(cdf, pointers, side="right"), len(weights) - 1)
