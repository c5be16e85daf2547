"""Scan matching against the last few scans: the motion between scans at the lidar's own accuracy.

A saved map holds cells, not end points: a match against it is off by up to half a cell per wall,
by an amount that changes as other walls come into view. The last scans, placed at their estimated
poses, hold the end points themselves; a point-to-line ICP (slam/refine.py, as the SLAM front end)
against their per-cell means gives the motion since them without that quantisation. The estimate
is then this prediction corrected by the map match with a small weight (pose_fusion.py), so the
map pins down where the robot is while the scans decide how it moved.
"""

from __future__ import annotations

from collections import deque
from types import SimpleNamespace

import numpy as np

import se2
from slam.refine import match_information, refine_pose


class LocalWindow:
    """The end points (world frame) of the last ``scans`` scans; ``match`` a new scan against them."""

    def __init__(self, scans: int = 5, resolution_m: float = 0.05, max_range_m: float = 10.0) -> None:
        self.window: deque[np.ndarray] = deque(maxlen=scans)
        self.resolution, self.max_range = resolution_m, max_range_m

    def clear(self) -> None:
        self.window.clear()

    def add(self, points: np.ndarray, pose: np.ndarray) -> None:
        """Keep a scan's robot-frame end points (K, 2) placed at ``pose`` (3,)."""
        near = points[np.hypot(points[:, 0], points[:, 1]) <= self.max_range]
        self.window.append(se2.transform_points(pose, near))

    def _grid(self) -> SimpleNamespace:
        pts = np.vstack(self.window)
        res = self.resolution
        origin = pts.min(axis=0) - 4 * res
        cells = np.floor((pts - origin) / res).astype(np.int64)
        w, h = cells.max(axis=0) + 5
        flat = cells[:, 1] * w + cells[:, 0]  # per-cell sums by bincount (np.add.at took 1.3 ms a scan)
        counts = np.bincount(flat, minlength=h * w).astype(np.int32).reshape(h, w)
        sums = np.stack([np.bincount(flat, (pts[:, 0] - origin[0]) / res - cells[:, 0], h * w),
                         np.bincount(flat, (pts[:, 1] - origin[1]) / res - cells[:, 1], h * w)], axis=1).reshape(h, w, 2)
        return SimpleNamespace(prob=(counts > 0).astype(np.float64), sums=sums, counts=counts, origin=origin, resolution=res)

    def match(self, points: np.ndarray, guess: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(pose (3,), information per unit point variance (3, 3)) of ``points`` against the window from
        ``guess``; None with an empty window or too few matched points."""
        if not self.window:
            return None
        near = points[np.hypot(points[:, 0], points[:, 1]) <= self.max_range]
        if len(near) < 20:
            return None
        grid = self._grid()
        pose = refine_pose(grid, near, guess, translation_weight=0.05, rotation_weight=0.05, iterations=15,
                           search_cells=3, occupied_probability=0.5, huber_m=0.05)
        info, used = match_information(grid, near, pose, 2, 0.5)
        if used < 0.5 * len(near):
            return None
        return pose, info
