"""Where a trial may walk on a live map: headings whose whole walk runs through cells the map knows are free.

An adaptation trial on the robot walks ``need_m`` out along its heading and back. It must stay in
the area already mapped, so before each trial the heading is chosen on the live occupancy grid:
the robot's footprint (a disc of ``radius_m``) swept along the ray must cover only cells known to be
free (``0 <= value < free_thresh``, the navigator's free: unknown space and walls both end a ray).
Known-free rather than "not occupied", as a person watching would expect: the robot never walks
where its own lidar has not looked. Plain functions over the grid's arrays (int8, -1 unknown, 0..100, row 0 = lowest y).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

FREE_THRESH = 50  # occupancy percent below which a cell is free: the navigator's costmap rule (nav/costmap.py), "more
# likely free than not", which a live SLAM map gives a cell after its first lidar miss (40)


def safe_centres(data: np.ndarray, resolution: float, radius_m: float, free_thresh: int = FREE_THRESH) -> np.ndarray:
    """(H, W) bool: cells where the robot's centre may be, every cell within ``radius_m`` known free."""
    free = (np.asarray(data) >= 0) & (np.asarray(data) < free_thresh)
    if not free.any():
        return free
    dist = ndimage.distance_transform_edt(free) * float(resolution)  # distance to the nearest cell not known free
    return dist > radius_m + 0.5 * resolution  # that cell's edge, half a cell nearer than its centre


def cell_of(xy: np.ndarray, resolution: float, origin: tuple[float, float, float]) -> tuple[int, int]:
    """(row, col) of world point ``xy`` (the grid is axis-aligned: origin yaw 0, as SLAM writes it)."""
    return int(np.floor((xy[1] - origin[1]) / resolution)), int(np.floor((xy[0] - origin[0]) / resolution))


def is_safe(safe: np.ndarray, resolution: float, origin: tuple[float, float, float], xy: np.ndarray) -> bool:
    """Is world point ``xy`` a safe centre (False off the grid)."""
    r, c = cell_of(np.asarray(xy, dtype=float), resolution, origin)
    return 0 <= r < safe.shape[0] and 0 <= c < safe.shape[1] and bool(safe[r, c])


def clear_along(safe: np.ndarray, resolution: float, origin: tuple[float, float, float], xy: np.ndarray, heading: float,
                max_m: float) -> float:
    """How far [m] (up to ``max_m``) the centre can go from ``xy`` along ``heading`` over safe centres only."""
    step = 0.5 * resolution
    d = np.arange(0.0, max_m + step, step)
    pts = np.asarray(xy, dtype=float)[None, :] + d[:, None] * np.array([np.cos(heading), np.sin(heading)])[None, :]
    ok = np.array([is_safe(safe, resolution, origin, p) for p in pts])
    if ok.all():
        return float(max_m)
    first_bad = int(np.argmin(ok))
    return float(max(d[first_bad] - step, 0.0))


def choose_heading(data: np.ndarray, resolution: float, origin: tuple[float, float, float], pose: np.ndarray, need_m: float,
                   radius_m: float, n_headings: int = 72, free_thresh: int = FREE_THRESH) -> tuple[float | None, dict]:
    """The heading for a walk of ``need_m`` from ``pose`` (x, y, yaw), or None when none is free that far.

    The robot's own heading when it is free (no turn); else the heading of the longest free ray (turn
    in place toward it first). Returns (heading or None, detail: the clear distance ahead and the longest ray).
    """
    safe = safe_centres(data, resolution, radius_m, free_thresh)
    xy, yaw = np.asarray(pose[:2], dtype=float), float(pose[2])
    reach = need_m + 2 * resolution
    ahead = clear_along(safe, resolution, origin, xy, yaw, reach)
    headings = yaw + np.arange(n_headings) * (2 * np.pi / n_headings)
    clear = np.array([clear_along(safe, resolution, origin, xy, h, 3 * reach) for h in headings])
    k = int(np.argmax(clear))
    detail = {"ahead_m": ahead, "longest_m": float(clear[k]), "longest_heading": float(np.angle(np.exp(1j * headings[k]))),
              "start_safe": is_safe(safe, resolution, origin, xy)}
    if ahead >= need_m:
        return yaw, detail
    if clear[k] >= need_m:
        return detail["longest_heading"], detail
    return None, detail
