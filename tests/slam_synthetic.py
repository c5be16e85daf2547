"""Synthetic lidar data for the SLAM tests: a known raster world, an exact ray caster, paths.

Not a test module (no test_ prefix): tests/test_slam_synthetic.py and friends import it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

import se2

RES = 0.05  # [m / cell] of the ground-truth raster


def make_world() -> tuple[np.ndarray, np.ndarray]:
    """A 16 m x 12 m floor (occupied (H, W) bool, origin (2,)): walls, a central block, pillars, alcoves."""
    h, w = int(12 / RES), int(16 / RES)
    occ = np.zeros((h, w), dtype=bool)

    def box(x0: float, y0: float, x1: float, y1: float) -> None:
        occ[int(y0 / RES):int(math.ceil(y1 / RES)), int(x0 / RES):int(math.ceil(x1 / RES))] = True

    for x0, y0, x1, y1 in [(0, 0, 16, 0.2), (0, 11.8, 16, 12), (0, 0, 0.2, 12), (15.8, 0, 16, 12),  # outer walls
                           (5, 4.5, 11, 7.5),  # central block
                           (2.0, 2.0, 2.4, 2.4), (13.5, 9.6, 13.9, 10.0), (7.0, 1.2, 7.3, 1.5), (9.5, 10.4, 9.9, 10.7),
                           (3.0, 0.2, 3.2, 1.4), (12.5, 10.6, 12.7, 11.8), (0.2, 8.0, 1.2, 8.2), (14.8, 3.0, 15.8, 3.2),
                           (4.0, 10.2, 4.6, 10.4), (11.8, 1.2, 12.0, 1.9)]:
        box(x0, y0, x1, y1)
    return occ, np.zeros(2)


@numba.njit(cache=True)
def _cast(occ, ox, oy, res, xs, ys, angles, max_range):  # noqa: ANN001
    h, w = occ.shape
    out = np.full(len(angles), np.nan)
    for k in range(len(angles)):
        dx, dy = math.cos(angles[k]), math.sin(angles[k])
        u, v = (xs[k] - ox) / res, (ys[k] - oy) / res
        c, r = int(math.floor(u)), int(math.floor(v))
        sc = 1 if dx > 0 else -1
        sr = 1 if dy > 0 else -1
        tmc = ((c + (1 if dx > 0 else 0)) - u) * res / dx if dx != 0 else np.inf
        tmr = ((r + (1 if dy > 0 else 0)) - v) * res / dy if dy != 0 else np.inf
        tdc = abs(res / dx) if dx != 0 else np.inf
        tdr = abs(res / dy) if dy != 0 else np.inf
        t = 0.0
        while t <= max_range:
            if tmc < tmr:
                t, c, tmc = tmc, c + sc, tmc + tdc
            else:
                t, r, tmr = tmr, r + sr, tmr + tdr
            if r < 0 or c < 0 or r >= h or c >= w:
                break
            if occ[r, c]:
                out[k] = t
                break
    return out


def raycast(occ: np.ndarray, origin: np.ndarray, poses: np.ndarray, angles: np.ndarray, max_range: float) -> np.ndarray:
    """Exact ranges (N,) [m] of beam k cast from poses[k] (N, 3) (or one pose (3,)) at sensor angle angles[k].

    NaN = nothing within max_range.
    """
    poses = np.broadcast_to(np.asarray(poses, dtype=float), (len(angles), 3))
    return _cast(occ, float(origin[0]), float(origin[1]), RES, np.ascontiguousarray(poses[:, 0]),
                 np.ascontiguousarray(poses[:, 1]), np.asarray(angles, dtype=float) + poses[:, 2], float(max_range))


def loop_path(t: np.ndarray, speed_mps: float = 0.4, ramp_s: float = 2.0) -> np.ndarray:
    """Poses (N, 3) at times t [s] along a rounded rectangle around the central block (perimeter ~31 m).

    Starts at rest and speeds up uniformly over ``ramp_s``, as a robot does.
    """
    x0, y0, x1, y1, rad = 2.5, 2.5, 13.5, 9.5, 1.2  # straight segments plus quarter circles
    lx, ly = x1 - x0 - 2 * rad, y1 - y0 - 2 * rad
    arc = 0.5 * math.pi * rad
    seg = [lx, arc, ly, arc, lx, arc, ly, arc]
    perim = sum(seg)
    t = np.asarray(t, dtype=float)
    dist = np.where(t < ramp_s, 0.5 * speed_mps * t**2 / ramp_s, speed_mps * (t - 0.5 * ramp_s))
    s = np.mod(dist, perim)
    out = np.zeros((len(s), 3))
    starts = [(x0 + rad, y0, 0.0), (x1 - rad, y0 + rad, -0.5 * math.pi), (x1, y0 + rad, 0.5 * math.pi),
              (x1 - rad, y1 - rad, 0.0), (x1 - rad, y1, math.pi), (x0 + rad, y1 - rad, 0.5 * math.pi),
              (x0, y1 - rad, -0.5 * math.pi), (x0 + rad, y0 + rad, math.pi)]
    edges = np.cumsum([0.0] + seg)
    for i, si in enumerate(s):
        k = int(np.searchsorted(edges, si, side="right") - 1)
        d = si - edges[k]
        sx, sy, sa = starts[k]
        if k % 2 == 0:  # straight: heading 0, pi/2, pi, -pi/2
            head = [0.0, 0.5 * math.pi, math.pi, -0.5 * math.pi][k // 2]
            out[i] = (sx + d * math.cos(head), sy + d * math.sin(head), head)
        else:  # quarter circle (centre sx, sy), turning left
            a = sa + d / rad
            out[i] = (sx + rad * math.cos(a), sy + rad * math.sin(a), a + 0.5 * math.pi)
    out[:, 2] = se2.wrap(out[:, 2])
    return out


@dataclass(frozen=True)
class Scan:
    """A LidarScan-like revolution (what SlamEngine.add_scan reads)."""

    stamp: float
    angles: np.ndarray
    ranges: np.ndarray
    offsets: np.ndarray


def simulate(duration_s: float, rng: np.random.Generator, rate_hz: float = 5.5, beams: int = 360,
             noise_m: float = 0.01, max_range: float = 12.0, speed_mps: float = 0.4,
             sweep: bool = True) -> tuple[list[Scan], np.ndarray]:
    """Rotating-head scans along loop_path (each beam cast from the pose at its own time) and the true poses at the stamps."""
    occ, origin = make_world()
    period = 1.0 / rate_hz
    angles = np.linspace(-math.pi, math.pi, beams, endpoint=False)
    offsets = np.arange(beams) * period / beams
    scans, truth = [], []
    for i in range(int(duration_s * rate_hz)):
        stamp = i * period
        poses = loop_path(stamp + (offsets if sweep else 0.0 * offsets), speed_mps)
        ranges = raycast(occ, origin, poses, angles, max_range)
        ranges = ranges + rng.normal(0.0, noise_m, beams)
        ranges[rng.random(beams) < 0.03] = np.nan  # drop-outs
        scans.append(Scan(stamp, angles, ranges, offsets))
        truth.append(poses[0])
    return scans, np.array(truth)
