"""What a diagnosis replays: the targets, the start state and the estimated motion of one window."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TwinWindow:
    """A few seconds of the robot's life, enough to replay under each fault hypothesis.

    The start state is the nominal shadow model's, re-anchored to the estimate at t[0], so a
    hypothesis rollout starts where the robot was believed to be and is compared with est_poses.
    """

    t: np.ndarray            # (T,) robot time of each tick [s]
    q_targets: np.ndarray    # (T, 8, 3) joint targets sent [rad]
    powered: np.ndarray      # (T,) bool
    start_qpos: np.ndarray   # nominal shadow model's qpos at t[0] (re-anchored to the estimate)
    start_qvel: np.ndarray
    est_poses: np.ndarray    # (T, 3) the estimator's pose (SLAM / localisation + odometry) at each tick
    scans: tuple = ()        # optional (stamp, LidarScan) pairs in the window
    grid: object = None      # optional map (slam.GridMap) the scans can be predicted on
