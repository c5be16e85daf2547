"""The shadow twin's recent window: what the robot was told and where the estimator saw it go."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TwinWindow:
    t: np.ndarray            # (T,) robot time of each tick [s]
    q_targets: np.ndarray    # (T, 8, 3) joint targets sent [rad]
    powered: np.ndarray      # (T,) bool
    start_qpos: np.ndarray   # nominal shadow model's qpos at t[0] (re-anchored to the estimate)
    start_qvel: np.ndarray
    est_poses: np.ndarray    # (T, 3) the estimator's pose (SLAM / localisation + odometry) at each tick
    scans: tuple = ()        # optional (stamp, LidarScan) pairs in the window, for the predicted-vs-measured scan
    grid: object = None      # optional map (slam.GridMap) the scans can be predicted on
