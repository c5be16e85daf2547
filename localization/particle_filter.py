"""The particle filter (AMCL's ``pf``): weights, resampling with KLD-sampling, random-particle injection.

Per sensor update (Thrun et al., "Probabilistic Robotics", table 8.2, Augmented_MCL, and table 8.4,
KLD_Sampling_MCL): w_i *= p(z | x_i); the fit of the scan to the cloud (expected per-beam likelihood,
relative to an end point exactly on a wall) feeds a slow and a fast running average; when the fast
one falls below the slow one (the scan fits worse than it used to, for a while: a kidnapped robot,
a wrong convergence), a fraction max(0, 1 - w_fast / w_slow) of the resampled particles is drawn uniformly over the
free space, once w_fast / w_slow is below recovery_ratio (AMCL: 1; below 1 a dead band keeps a
cluttered scene's ordinary dips in the fit from injecting particles that can win by chance). Resampling (low variance) happens only when the effective sample
size drops below a ratio of N, or when particles are to be injected; its size follows KLD-sampling.
AmclConfig() turns the AMCL injection off (alphas 0) and recovers with amcl.py's lost detector
(``add_uniform``); the mechanism stays for Nav2 tunings that set recovery_alpha_slow / _fast.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from localization.clustering import Cluster, best_cluster, clusters
from localization.free_space import FreeSpace
from localization.kld import kld_count
from localization.resampling import effective_sample_size, low_variance_indices


@numba.njit(cache=True, nogil=True)
def _reweigh(weights, log_lik, n_beams, best_log_p):  # noqa: ANN001
    """(fit, new normalised weights): the fit is sum w_i exp(log_lik_i / n_beams - best_log_p) (the
    geometric-mean beam likelihood relative to a beam on a wall), the weights w_i exp(log_lik_i),
    normalised in the log domain (one pass each instead of eight numpy temporaries)."""
    n = weights.shape[0]
    fit = 0.0
    logw = np.empty(n)
    top = -np.inf
    for i in range(n):
        fit += weights[i] * math.exp(log_lik[i] / n_beams - best_log_p)
        logw[i] = math.log(max(weights[i], 1e-300)) + log_lik[i]
        top = max(top, logw[i])
    total = 0.0
    for i in range(n):
        logw[i] = math.exp(logw[i] - top)
        total += logw[i]
    for i in range(n):
        logw[i] /= total
    return fit, logw


class ParticleFilter:
    """Particles (N, 3) with normalised weights (N,)."""

    def __init__(self, free: FreeSpace, rng: np.random.Generator, min_particles: int = 500,
                 max_particles: int = 5000, pf_err: float = 0.05, pf_z: float = 0.99, kld_cell_m: float = 0.5,
                 kld_cell_rad: float = np.deg2rad(10.0), resample_ess_ratio: float = 0.5,
                 recovery_alpha_slow: float = 0.001, recovery_alpha_fast: float = 0.1, recovery_ratio: float = 1.0) -> None:
        if not 1 <= min_particles <= max_particles:
            raise ValueError(f"need 1 <= min_particles <= max_particles, got {min_particles}, {max_particles}")
        self.free, self.rng = free, rng
        self.min_particles, self.max_particles = int(min_particles), int(max_particles)
        self.pf_err, self.pf_z = pf_err, pf_z
        self.cell_m, self.cell_rad = kld_cell_m, kld_cell_rad
        self.resample_ess_ratio = resample_ess_ratio
        self.alpha_slow, self.alpha_fast = recovery_alpha_slow, recovery_alpha_fast
        self.recovery_ratio = recovery_ratio  # a dead band: scans that fit a little worse than usual inject nothing
        self.particles = np.zeros((0, 3))
        self.weights = np.zeros(0)
        self.w_slow = self.w_fast = 0.0
        self._n_fits = 0
        self.fit = 0.0  # last scan's fit (expected per-beam likelihood ratio, 0..1)
        self.resamples = 0
        self.injected = 0  # random particles injected so far

    # ---- initialisation ---------------------------------------------------------------------
    def init_gaussian(self, mean: np.ndarray, cov: np.ndarray, n: int | None = None) -> None:
        """Particles around a known pose (SetPose / an initial pose), N(mean, cov)."""
        n = n or self.max_particles
        p = self.rng.multivariate_normal(np.asarray(mean, dtype=float), np.asarray(cov, dtype=float), n)
        p[:, 2] = np.mod(p[:, 2] + np.pi, 2 * np.pi) - np.pi
        self._set(p)

    def init_uniform(self, n: int | None = None) -> None:
        """Global localisation: particles spread uniformly over the free space."""
        self._set(self.free.sample(n or self.max_particles, self.rng))

    def add_uniform(self, n: int) -> None:
        """Re-initialise globally but keep the current hypotheses: the cloud (resampled to equal weights)
        joined by ``n`` particles uniform over the free space, all weighing the same (the lost detector's reset)."""
        kept = self.particles[low_variance_indices(self.weights, len(self.particles), self.rng)]
        self.injected += int(n)
        self._set_keep_averages(np.vstack([kept, self.free.sample(int(n), self.rng)]))

    def _set(self, particles: np.ndarray) -> None:
        self.particles = particles
        self.weights = np.full(len(particles), 1.0 / len(particles))
        self.w_slow = self.w_fast = 0.0
        self._n_fits = 0

    # ---- updates ----------------------------------------------------------------------------
    def weigh(self, log_lik: np.ndarray, n_beams: int, best_log_p: float) -> None:
        """Multiply the weights by exp(log_lik) (N,); track the fit for injection."""
        self.fit, self.weights = _reweigh(self.weights, np.ascontiguousarray(log_lik, dtype=np.float64),
                                          float(max(n_beams, 1)), float(best_log_p))
        # warm-up: over the first 1 / alpha_fast updates since (re)initialisation both averages are the
        # plain mean of the fits, then they run at their rates. AMCL starts both at the first fit,
        # which, taken before the cloud converged, keeps w_slow far too low for a thousand updates
        # (and so never injects).
        self._n_fits += 1
        warm = 1.0 / self._n_fits if self._n_fits <= 1.0 / max(self.alpha_fast, 1e-9) else 0.0
        self.w_slow += max(self.alpha_slow, warm) * (self.fit - self.w_slow)
        self.w_fast += max(self.alpha_fast, warm) * (self.fit - self.w_fast)

    @property
    def injection_probability(self) -> float:
        if self.alpha_slow <= 0 or self.alpha_fast <= 0 or self.w_slow <= 0:
            return 0.0
        ratio = self.w_fast / self.w_slow
        return max(0.0, 1.0 - ratio) if ratio < self.recovery_ratio else 0.0

    @property
    def ess(self) -> float:
        return effective_sample_size(self.weights)

    def maybe_resample(self, score=None, candidates: int = 0, n_beams: int = 60) -> bool:  # noqa: ANN001
        """Resample (KLD-sized, low variance, with injection) if N_eff dropped or injection is due.

        ``score(poses (M, 3)) -> log-likelihoods (M,)`` of the current scan and ``candidates`` > 0: the
        injected particles are drawn from ``candidates`` uniform poses in proportion to how well the
        scan fits there (tempered), not uniformly: sensor-resetting localisation (Lenser and Veloso 2000),
        so a kidnapped robot is found as a global start is, in one or two updates.
        """
        p_inject = self.injection_probability
        if self.ess >= self.resample_ess_ratio * len(self.weights) and p_inject <= 0.0:
            return False
        idx = low_variance_indices(self.weights, self.max_particles, self.rng)
        cand = self.particles[self.rng.permutation(idx)]
        if p_inject > 0.0:
            inject = self.rng.random(len(cand)) < p_inject
            cand[inject] = self._random_poses(int(inject.sum()), score, candidates, n_beams)
        n = kld_count(cand, self.cell_m, self.cell_rad, self.pf_err, self.pf_z, self.min_particles, self.max_particles)
        if p_inject > 0.0:
            # AMCL resets w_slow = w_fast = 0 here, which stops injecting after one batch; we keep the
            # averages, so injection goes on while the scan fits worse than it used to (a kidnapped
            # robot is relocalised by many batches; once a good cluster wins the fit recovers, it stops)
            self.injected += int(inject[:n].sum())
        self._set_keep_averages(cand[:n])
        self.resamples += 1
        return True

    def _random_poses(self, n: int, score, candidates: int, n_beams: int) -> np.ndarray:  # noqa: ANN001
        if score is None or candidates <= 0 or n == 0:
            return self.free.sample(n, self.rng)
        pool = self.free.sample(max(candidates, n), self.rng)
        ll = score(pool)
        w = np.exp((ll - ll.max()) * 10.0 / max(n_beams, 1))  # tempered: a tenth of a beam's log-likelihood each
        return pool[low_variance_indices(w / w.sum(), n, self.rng)]

    def _set_keep_averages(self, particles: np.ndarray) -> None:
        self.particles = particles
        self.weights = np.full(len(particles), 1.0 / len(particles))

    # ---- estimate ---------------------------------------------------------------------------
    def clusters(self) -> list[Cluster]:
        """Hypotheses, heaviest first (the estimate is the first one's mean)."""
        return clusters(self.particles, self.weights, self.cell_m, self.cell_rad)

    def best_cluster(self) -> tuple[Cluster, int]:
        """(the heaviest cluster, the number of clusters): the estimate's statistics only (cheaper)."""
        return best_cluster(self.particles, self.weights, self.cell_m, self.cell_rad)
