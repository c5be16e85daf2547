"""Obstacles from every scan: the stop check in the direction of travel, and the costmap's obstacle layer.

``free_distance`` is the original design's ``detect_obstacles``: how far the robot's footprint (a
circle) can move along a direction before it touches a scan point. The navigator stops when that
is less than the stopping distance at its speed (latency of one scan + braking at the gait's
deceleration + a margin), so it stops before contact, and replans around what it saw.

``raytrace_scan`` is Nav2's obstacle layer on our grid: scan end points within ``obstacle_range_m``
mark cells; the cells a later ray passes through are cleared (raytrace clearing), so a box that is
taken away frees its cells again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True)
class ObstacleConfig:
    robot_radius_m: float = 0.29
    stop_margin_m: float = 0.08  # kept between the footprint and an obstacle when stopped [m]
    latency_s: float = 0.25  # scan age + one tick: how long an obstacle can be there before we know [s]
    max_decel_mps2: float = 0.5  # the gait's slew limit (GaitParams.max_accel_mps2)
    obstacle_range_m: float = 2.5  # scan hits nearer than this mark the obstacle layer (Nav2's obstacle_max_range)
    raytrace_range_m: float = 3.0  # rays clear cells up to this range (Nav2's raytrace_max_range)
    min_range_m: float = 0.15  # returns nearer than this are the robot's own legs or noise
    clear_gap_m: float = 0.15  # rays stop clearing this short of their return [m]


def free_distance(points: np.ndarray, direction: np.ndarray, radius_m: float) -> float:
    """How far [m] a circle of ``radius_m`` at the origin can move along ``direction`` (2,) before it touches a point.

    Points (N, 2) in the same frame as ``direction``; inf when nothing is in the swept band.
    Points already inside the circle count as distance 0 (contact now).
    """
    n = float(np.hypot(direction[0], direction[1]))
    if n < 1e-9 or len(points) == 0:
        return math.inf
    u = np.asarray(direction, dtype=float) / n
    along = points @ u
    lateral = np.abs(points[:, 0] * u[1] - points[:, 1] * u[0])
    band = lateral < radius_m
    inside = np.hypot(points[:, 0], points[:, 1]) < radius_m
    if inside.any():
        return 0.0
    hit = band & (along > 0)
    if not hit.any():
        return math.inf
    return float(np.min(along[hit] - np.sqrt(radius_m ** 2 - lateral[hit] ** 2)))


def stopping_distance(speed_mps: float, cfg: ObstacleConfig) -> float:
    """Distance [m] covered before the robot stands: latency at speed, then braking, plus the margin."""
    v = abs(speed_mps)
    return v * cfg.latency_s + v * v / (2.0 * cfg.max_decel_mps2) + cfg.stop_margin_m


def stoppable_speed(free_m: float, cfg: ObstacleConfig) -> float:
    """The one "never faster than you can stop" rule: the speed [m/s] that brakes to a stand within
    ``free_m`` [m] of free distance less the stop margin, at the gait's deceleration."""
    return math.sqrt(2.0 * cfg.max_decel_mps2 * max(free_m - cfg.stop_margin_m, 0.0))


@numba.njit(cache=True, nogil=True)
def _raytrace(mark, r0, c0, rows, cols, returned, hit, clear_cells, keep_cells):
    """Clear the cells along each ray, stopping ``keep_cells`` short of a return, then mark the end cells of the hits.

    The gap keeps an obstacle's marks when the next scan sees its face a cell nearer or farther
    (the body moves during a revolution, the pose has errors): clearing right up to the return
    would wipe them and the obstacle would flicker in and out of the costmap.
    """
    h, w = mark.shape
    for k in range(rows.shape[0]):
        dr, dc = rows[k] - r0, cols[k] - c0
        n = max(abs(dr), abs(dc))
        if n == 0:
            continue
        m = min(n - keep_cells if returned[k] else n, clear_cells)
        for i in range(m):
            r = int(math.floor(r0 + 0.5 + dr * i / n))
            c = int(math.floor(c0 + 0.5 + dc * i / n))
            if 0 <= r < h and 0 <= c < w:
                mark[r, c] = False
    for k in range(rows.shape[0]):
        if hit[k] and 0 <= rows[k] < h and 0 <= cols[k] < w:
            mark[rows[k], cols[k]] = True


def raytrace_scan(mark: np.ndarray, pose: np.ndarray, angles: np.ndarray, ranges: np.ndarray, origin_xy: np.ndarray,
                  resolution_m: float, cfg: ObstacleConfig) -> np.ndarray:
    """The obstacle layer ``mark`` (H, W) bool after one scan taken at ``pose`` (3,) world: a new array.

    Grid: lower-left corner ``origin_xy`` (2,) [m], ``resolution_m``; rows = y, as the costmap.
    """
    out = np.array(mark, dtype=bool, copy=True)
    ok = np.isfinite(ranges) & (ranges >= cfg.min_range_m)
    a = angles + pose[2]
    r = np.minimum(np.where(ok, ranges, cfg.raytrace_range_m), cfg.raytrace_range_m)
    hit = ok & (ranges <= cfg.obstacle_range_m)
    ex, ey = pose[0] + r * np.cos(a), pose[1] + r * np.sin(a)
    cols = np.floor((ex - origin_xy[0]) / resolution_m).astype(np.int64)
    rows = np.floor((ey - origin_xy[1]) / resolution_m).astype(np.int64)
    c0 = int(math.floor((pose[0] - origin_xy[0]) / resolution_m))
    r0 = int(math.floor((pose[1] - origin_xy[1]) / resolution_m))
    returned = ok & (ranges <= cfg.raytrace_range_m)
    _raytrace(out, r0, c0, rows, cols, returned, hit, int(cfg.raytrace_range_m / resolution_m), int(round(cfg.clear_gap_m / resolution_m)))
    return out
