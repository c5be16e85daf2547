"""Likelihood-field sensor model: how well each particle's scan end points fall on the map's walls.

Thrun, Burgard, Fox, "Probabilistic Robotics", sec. 6.4 (likelihood field for range finders), as
nav2_amcl's ``LikelihoodFieldModel``: per end point at distance d from the nearest occupied cell
(a Euclidean distance transform of the map, clipped at ``laser_likelihood_max_dist``; end points
off the map count as that distance), p = z_hit exp(-d^2 / (2 sigma_hit^2)) + z_rand / max_range.
Beams with no return, or outside [min_range, max_range], are skipped; ``max_beams`` evenly spaced
beams are used per scan. The log of p is precomputed per cell, so a particle's log-likelihood is a
sum of table look-ups (numba, particles x beams). Unlike Nav2's ad-hoc sum of p^3,
the log-likelihood is the proper product over beams; the filter tempers it (particle_filter.py).
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
from scipy import ndimage

from slam.map_io import GridMap


@numba.njit(cache=True, fastmath=True, boundscheck=False, nogil=True)
def _log_likelihoods(particles, px, py, flat, width, ox, oy, inv_res, u_max, v_max):  # noqa: ANN001
    """Sum of log p over the beams for each particle, on the padded table (see LikelihoodField.flat).

    Per particle, two loops: the beams' cell indices first (branch-free: the coordinates are clamped
    onto the table's border ring, which holds the off-map value; LLVM turns this loop into SIMD
    code), then the look-ups. One loop doing both ran 2.3x slower: scalar floor/compare per beam,
    not the memory, was the cost (a look-up-free variant took as long)."""
    n, k = particles.shape[0], px.shape[0]
    out = np.empty(n)
    idx = np.empty(k, np.int32)
    for i in range(n):
        c, s = math.cos(particles[i, 2]), math.sin(particles[i, 2])
        x, y = particles[i, 0] - ox, particles[i, 1] - oy
        for j in range(k):
            u = min(max((x + c * px[j] - s * py[j]) * inv_res + 1.0, 0.0), u_max)  # +1: the border ring
            v = min(max((y + s * px[j] + c * py[j]) * inv_res + 1.0, 0.0), v_max)
            idx[j] = np.int32(v) * width + np.int32(u)
        acc = 0.0
        for j in range(k):
            acc += flat[idx[j]]
        out[i] = acc
    return out


def subsample_beams(points: np.ndarray, max_beams: int) -> np.ndarray:
    """``max_beams`` points evenly spaced in scan order (all when fewer). (K, 2) -> (M, 2)."""
    if max_beams <= 0 or len(points) <= max_beams:
        return points
    return points[_beam_indices(len(points), max_beams)]


@functools.lru_cache(maxsize=64)
def _beam_indices(n: int, max_beams: int) -> np.ndarray:
    """The indices subsample_beams keeps (a scan's count repeats: cached, read-only)."""
    idx = np.round(np.linspace(0, n - 1, max_beams)).astype(int)
    idx.setflags(write=False)
    return idx


class LikelihoodField:
    """The precomputed field of a map and the per-particle scan log-likelihood."""

    def __init__(self, grid: GridMap, z_hit: float = 0.5, z_rand: float = 0.5, sigma_hit: float = 0.2,
                 laser_likelihood_max_dist: float = 2.0, laser_max_range: float = 12.0) -> None:
        if not sigma_hit > 0 or not laser_max_range > 0:
            raise ValueError(f"sigma_hit and laser_max_range must be > 0, got {sigma_hit}, {laser_max_range}")
        self.grid = grid
        occupied = grid.occupied()
        if not occupied.any():
            raise ValueError("the map has no occupied cell: nothing to localise against")
        # distance [m] from every cell centre to the nearest occupied cell centre
        self.distance_m = np.minimum(ndimage.distance_transform_edt(~occupied) * grid.resolution,
                                     laser_likelihood_max_dist).astype(np.float32)  # (H, W)
        z_rand_mult = z_rand / laser_max_range
        d2 = self.distance_m.astype(np.float64) ** 2
        self.table = np.log(z_hit * np.exp(-d2 / (2 * sigma_hit**2)) + z_rand_mult)  # (H, W) log p per end point
        self.outside = float(math.log(z_hit * math.exp(-laser_likelihood_max_dist**2 / (2 * sigma_hit**2)) + z_rand_mult))
        self.best = float(math.log(z_hit + z_rand_mult))  # log p of an end point on a wall
        # the table with a one-cell ring of the off-map value, flattened: the kernel clamps instead of testing
        h, w = self.table.shape
        if (h + 2) * (w + 2) >= 2**31:
            raise ValueError(f"map of {h} x {w} cells is too large for the likelihood kernel's int32 indices")
        padded = np.full((h + 2, w + 2), self.outside)
        padded[1:-1, 1:-1] = self.table
        self.flat = padded.ravel()  # ((H + 2) * (W + 2),)
        self._width = w + 2
        self._u_max, self._v_max = w + 1.5, h + 1.5  # clamp bounds in padded cells (inside the ring's last cell)
        self._hit_tables: dict[float, np.ndarray] = {}  # hit_m -> padded 0 / 1 table of distance <= hit_m

    def log_likelihood(self, particles: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Sum over ``points`` (K, 2, robot frame) of log p, for each particle (N, 3) -> (N,)."""
        pts = np.asarray(points, dtype=np.float64)
        if len(pts) == 0:
            return np.zeros(len(particles))
        g = self.grid
        return _log_likelihoods(np.ascontiguousarray(particles, dtype=np.float64), np.ascontiguousarray(pts[:, 0]),
                                np.ascontiguousarray(pts[:, 1]), self.flat, self._width, float(g.origin[0]), float(g.origin[1]),
                                1.0 / g.resolution, self._u_max, self._v_max)

    def hit_fraction(self, pose: np.ndarray, points: np.ndarray, hit_m: float) -> float:
        """Fraction of ``points`` (K, 2, robot frame) within ``hit_m`` of an occupied cell at ``pose`` (3,)."""
        if len(points) == 0:
            return 0.0
        hits = self._hit_tables.get(hit_m)
        if hits is None:  # the same kernel on a 0 / 1 table: one call instead of a dozen numpy ones
            h, w = self.distance_m.shape
            padded = np.full((h + 2, w + 2), float(self.distance_m.max() <= hit_m))  # off the map: distance_at's clip
            padded[1:-1, 1:-1] = self.distance_m.astype(np.float64) <= hit_m  # as distance_at: float32 values, float64 compare
            hits = self._hit_tables[hit_m] = padded.ravel()
        pts = np.asarray(points, dtype=np.float64)
        g = self.grid
        n = _log_likelihoods(np.asarray(pose, dtype=np.float64).reshape(1, 3), np.ascontiguousarray(pts[:, 0]),
                             np.ascontiguousarray(pts[:, 1]), hits, self._width, float(g.origin[0]), float(g.origin[1]),
                             1.0 / g.resolution, self._u_max, self._v_max)[0]
        return float(n / len(pts))

    def distance_at(self, xy: np.ndarray) -> np.ndarray:
        """Distance to the nearest wall [m] at world points (K, 2) (the clip value off the map)."""
        rc = self.grid.world_to_cell(xy)
        h, w = self.distance_m.shape
        inside = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
        out = np.full(len(rc), float(self.distance_m.max()))
        out[inside] = self.distance_m[rc[inside, 0], rc[inside, 1]]
        return out
