"""The diagnosis' second likelihood term: the window's last scan against the world each hypothesis predicts.

Each hypothesis predicts where the body is during the last full scan of the window (its replayed
poses, at every beam's own time: the scan is de-skewed by the hypothesis' own motion) and what is
around it: the map the estimator has (``window.grid``) plus, for an obstacle hypothesis, its slab.
Without a map there is no term: a wall not mapped yet and a new obstacle would look alike. The measured returns are scored against
that predicted world with the likelihood-field range model (Thrun, Burgard, Fox, "Probabilistic
Robotics" 6.4; nav2_amcl's default ``likelihood_field``): per return at distance d from the
nearest predicted surface, p = Z_HIT exp(-d^2 / 2 SIGMA_HIT_M^2) + Z_RAND / range_max. It is the
comparison of the predicted scan with the measured one without casting rays per hypothesis: a
return where the predicted world has nothing (an unmapped box in front) is improbable under every
hypothesis but the one whose slab is there, and a return off the map's walls says the predicted pose
is off. Beams are correlated (one sweep, the same surfaces), so each counts for BEAM_WEIGHT of an
independent sample, as the motion term's ticks count for a fraction of one.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
from scipy import ndimage

SIGMA_HIT_M = 0.05  # a return's spread about the surface it hits: range noise, a box pushed a little, the map's cells
Z_HIT, Z_RAND = 0.8, 0.2  # the likelihood field's mixture: a hit, or a random return anywhere in range
MAX_DIST_M = 1.0  # distances beyond this count as this (Nav2's laser_likelihood_max_dist)
MAX_BEAMS = 90  # returns used, evenly spaced over the sweep
BEAM_WEIGHT = 0.2  # each return counts for this much of an independent sample
OCCUPIED = 50  # a grid cell above this is a wall (slam.map_io.GridMap: 0 free, 100 occupied, -1 unknown)


def last_scan(scans: Sequence[tuple[float, Any]], t: np.ndarray) -> Any | None:
    """The newest scan of ``(stamp, LidarScan)`` pairs whose whole sweep lies inside the window's ticks ``t``."""
    inside = [s for stamp, s in scans if stamp >= t[0] - 1e-9 and stamp + float(np.max(s.offsets, initial=0.0)) <= t[-1] + 1e-9]
    return inside[-1] if inside else None


def distance_field(grid: Any) -> tuple[np.ndarray, float, np.ndarray] | None:
    """(distance to the nearest wall per cell [m] (clipped at MAX_DIST_M), resolution, origin (2,)), or None without walls."""
    if grid is None:
        return None
    occupied = np.asarray(grid.data) > OCCUPIED
    if not occupied.any():
        return None
    res = float(grid.resolution)
    dist = np.minimum(ndimage.distance_transform_edt(~occupied) * res, MAX_DIST_M)
    return dist, res, np.asarray(grid.origin[:2], dtype=float)


def _map_distance(field: tuple[np.ndarray, float, np.ndarray] | None, xy: np.ndarray) -> np.ndarray:
    if field is None:
        return np.full(xy.shape[:-1], MAX_DIST_M)
    dist, res, origin = field
    ij = np.floor((xy - origin) / res).astype(int)  # (..., 2) column (x), row (y)
    inside = (ij[..., 0] >= 0) & (ij[..., 0] < dist.shape[1]) & (ij[..., 1] >= 0) & (ij[..., 1] < dist.shape[0])
    out = np.full(xy.shape[:-1], MAX_DIST_M)
    out[inside] = dist[ij[..., 1][inside], ij[..., 0][inside]]
    return out


def _slab_distance(xy: np.ndarray, slab: tuple[float, float, float], half: Sequence[float]) -> np.ndarray:
    """Distance [m] from points (..., 2) to a rectangle (x, y, heading) of half sizes ``half[:2]`` (0 inside)."""
    x, y, heading = slab
    c, s = math.cos(heading), math.sin(heading)
    dx, dy = xy[..., 0] - x, xy[..., 1] - y
    u, v = np.abs(c * dx + s * dy) - half[0], np.abs(-s * dx + c * dy) - half[1]
    return np.hypot(np.maximum(u, 0.0), np.maximum(v, 0.0))


def scan_log_likelihoods(scan: Any, t: np.ndarray, predicted: np.ndarray, slabs: Sequence[tuple[float, float, float] | None],
                         field: tuple[np.ndarray, float, np.ndarray] | None, mount_m: np.ndarray, range_min_m: float,
                         range_max_m: float, slab_half_m: Sequence[float]) -> np.ndarray:
    """(H,) log-likelihood of ``scan``'s returns under each hypothesis' predicted world poses (H, T, 3) at the ticks ``t``.

    ``slabs``: per hypothesis its obstacle rectangle (x, y, heading) in the world, or None.
    ``field``: ``distance_field(window.grid)`` (None: nothing but the slabs to hit).
    """
    ranges, angles = np.asarray(scan.ranges, dtype=float), np.asarray(scan.angles, dtype=float)
    ok = np.isfinite(ranges) & (ranges >= range_min_m) & (ranges <= range_max_m)
    idx = np.flatnonzero(ok)
    if len(idx) > MAX_BEAMS:
        idx = idx[np.round(np.linspace(0, len(idx) - 1, MAX_BEAMS)).astype(int)]
    if len(idx) == 0:
        return np.zeros(len(predicted))
    r, a = ranges[idx], angles[idx]
    local = np.stack([mount_m[0] + r * np.cos(a), mount_m[1] + r * np.sin(a)], axis=-1)  # (K, 2) body frame
    tb = float(scan.stamp) + np.asarray(scan.offsets, dtype=float)[idx]  # each return's own time
    yaw = np.unwrap(predicted[..., 2], axis=1)
    px = np.stack([np.interp(tb, t, p) for p in predicted[..., 0]])  # (H, K): the body at each return's time
    py = np.stack([np.interp(tb, t, p) for p in predicted[..., 1]])
    pth = np.stack([np.interp(tb, t, p) for p in yaw])
    c, s = np.cos(pth), np.sin(pth)
    world = np.stack([px + c * local[:, 0] - s * local[:, 1], py + s * local[:, 0] + c * local[:, 1]], axis=-1)  # (H, K, 2)
    d = _map_distance(field, world)
    for h, slab in enumerate(slabs):
        if slab is not None:
            d[h] = np.minimum(d[h], _slab_distance(world[h], slab, slab_half_m))
    d = np.minimum(d, MAX_DIST_M)
    logp = np.log(Z_HIT * np.exp(-0.5 * (d / SIGMA_HIT_M) ** 2) + Z_RAND / range_max_m)
    out = BEAM_WEIGHT * np.sum(logp, axis=1)
    return np.where(np.all(np.isfinite(predicted[..., :2]), axis=(1, 2)), out, -np.inf)
