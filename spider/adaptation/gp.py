"""Gaussian-process regression over behaviour descriptors with a given prior mean (plain numpy).

As in Intelligent Trial and Error (Cully et al. 2015): the prior mean at each behaviour is the
repertoire's predicted performance, a Matern 5/2 kernel of length ``length`` (descriptor units)
and amplitude ``sigma`` [m/s] says how far a measurement informs its neighbours, ``noise`` [m/s]
is a trial's measurement noise. The posterior is the prior corrected by the residuals of the
trials so far: mu(x) = P(x) + k(x, X) K^-1 (y - P(X)), var(x) = k(x, x) - k(x, X) K^-1 k(X, x).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve


def matern52(a: np.ndarray, b: np.ndarray, length: float, sigma: float) -> np.ndarray:
    """Kernel matrix (n, m) between points a (n, d) and b (m, d)."""
    r = np.sqrt(np.maximum(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1), 0.0)) / length
    s5 = np.sqrt(5.0) * r
    return sigma**2 * (1.0 + s5 + 5.0 / 3.0 * r**2) * np.exp(-s5)


def posterior(candidates: np.ndarray, prior: np.ndarray, x_obs: np.ndarray, y_obs: np.ndarray,
              prior_obs: np.ndarray, length: float = 0.4, sigma: float = 0.1, noise: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Posterior mean and standard deviation (n,) at ``candidates`` (n, d) with prior means ``prior`` (n,),
    given observations ``y_obs`` (t,) at ``x_obs`` (t, d) whose prior means are ``prior_obs`` (t,)."""
    candidates = np.asarray(candidates, dtype=float)
    mu, var = np.asarray(prior, dtype=float).copy(), np.full(len(candidates), sigma**2)
    if len(y_obs) == 0:
        return mu, np.sqrt(var)
    x_obs = np.asarray(x_obs, dtype=float)
    k_oo = matern52(x_obs, x_obs, length, sigma) + noise**2 * np.eye(len(x_obs))
    factor = cho_factor(k_oo, lower=True)
    k_co = matern52(candidates, x_obs, length, sigma)  # (n, t)
    mu += k_co @ cho_solve(factor, np.asarray(y_obs, dtype=float) - np.asarray(prior_obs, dtype=float))
    var -= np.einsum("ij,ji->i", k_co, cho_solve(factor, k_co.T))
    return mu, np.sqrt(np.maximum(var, 0.0))
