"""Submaps: probability grids built from consecutive keyframes, in their own frame (Cartographer).

A submap's pose in the local SLAM frame is (x, y, 0) at the keyframe that started it, so its grid
is axis-aligned in the local frame (unless the front end gives it another frame: grid dithering,
slam/dither.py). Two submaps are active at a time: each keyframe goes into
both, the older one (more complete) is matched against, and it is finished once it holds
``scans_per_submap`` keyframes; a new one starts every ``scans_per_submap / 2`` keyframes.
"""

from __future__ import annotations

import numpy as np

import se2
from slam.probability_grid import ProbabilityGrid


class Submap:
    """One submap: its local pose, grid and the keyframes inserted into it."""

    def __init__(self, index: int, local_pose: np.ndarray, resolution_m: float, p_hit: float = 0.55,
                 p_miss: float = 0.49, p_min: float = 0.12, p_max: float = 0.95, keep_heading: bool = False) -> None:
        self.index = index
        # (3,) in the local frame; heading 0 unless given (slam/dither.py turns the grid of each submap)
        self.local_pose = np.array([local_pose[0], local_pose[1], local_pose[2] if len(local_pose) > 2 and keep_heading else 0.0])
        self.grid = ProbabilityGrid(resolution_m, p_hit, p_miss, p_min, p_max)
        self.finished = False
        self._position_sum = np.zeros(2)

    def insert(self, scan_pose_local: np.ndarray, points: np.ndarray, sensor_xy: np.ndarray | None = None) -> None:
        """Insert scan end points (K, 2) in the body frame taken at ``scan_pose_local`` (3,).

        sensor_xy (2,): where the rays start, in the body frame (default: the body origin).
        """
        pose = se2.relative(self.local_pose, scan_pose_local)
        origin = pose[:2] if sensor_xy is None else se2.transform_points(pose, np.asarray(sensor_xy, dtype=float)[None])[0]
        self.grid.insert(origin, se2.transform_points(pose, points))
        self._position_sum += pose[:2]

    def finish(self) -> None:
        """No more insertions."""
        self.finished = True
        self.grid.release_marks()

    @property
    def num_scans(self) -> int:
        return self.grid.num_insertions

    @property
    def centre(self) -> np.ndarray:
        """Mean sensor position of its scans, in the submap frame (2,) [m]."""
        return self._position_sum / max(self.num_scans, 1)
