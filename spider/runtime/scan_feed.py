"""Every new scan as the estimator needs it: the motion prior at the scan's own stamp, in the world frame.

Gait odometry runs in its own start frame; the feed puts it in the world frame at the spawn pose
(SLAM starts there too) and samples it every tick, with the sim's ground truth when a truth
provider is given, so that each scan gets the odometry and the truth at its stamp (linear
interpolation between ticks). The covariance handed with it is that of the motion since the
previous scans, not the cumulative dead-reckoning covariance (docs/design.md): a cumulative one
would widen every scan match's search after a long walk.
"""

from __future__ import annotations

import bisect
from typing import Any

import numpy as np

import se2
from spider.robot.hal import LidarScan
from spider.runtime.protocols import GaitLike, TruthProvider
from spider.runtime.stream import ScanEvent, Truth


class PoseHistory:
    """(t, pose (3,)) samples; ``at(t)`` interpolates linearly (angles the short way round), clamped at the ends."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.pose: list[np.ndarray] = []

    def add(self, t: float, pose: Any) -> None:
        self.t.append(float(t))
        self.pose.append(pose)

    def at(self, t: float) -> np.ndarray:
        i = bisect.bisect_left(self.t, t)
        if i <= 0:
            return np.array(self.pose[0], dtype=float)
        if i >= len(self.t):
            return np.array(self.pose[-1], dtype=float)
        t0, t1 = self.t[i - 1], self.t[i]
        s = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
        return se2.interpolate(np.asarray(self.pose[i - 1], dtype=float), np.asarray(self.pose[i], dtype=float), s)


class ScanFeed:
    """Odometry and truth histories sampled each tick; scans -> ``ScanEvent`` with the prior at their stamp."""

    def __init__(self, gait: GaitLike, spawn: np.ndarray, truth: TruthProvider | None = None) -> None:
        self.gait, self.truth = gait, truth
        self.spawn = np.asarray(spawn, dtype=float)
        self.odom = PoseHistory()  # gait odometry, its start frame
        self.truth_history = PoseHistory()
        self.truth_now: Truth | None = None
        pose, cov = gait.odometry()
        self._at_last_scans = (np.array(pose, dtype=float), np.array(cov, dtype=float))

    def sample(self, t: float) -> None:
        """Gait odometry and ground truth at robot time ``t`` (cheap: every tick)."""
        self.odom.add(t, self.gait.odometry()[0])
        if self.truth is not None:
            self.truth_now = self.truth.sample()
            self.truth_history.add(t, self.truth_now.pose)

    def world_odom(self, t: float | None = None) -> np.ndarray:
        """Gait odometry in the world frame at robot time ``t`` (None: the latest sample)."""
        gait_pose = self.odom.pose[-1] if t is None else self.odom.at(t)
        return se2.compose(self.spawn, gait_pose)

    def events(self, scans: list[LidarScan]) -> list[ScanEvent]:
        """This tick's scans with their odometry, increment covariance and (sim) truth at each stamp."""
        if not scans:
            return []
        # one increment covariance for the scans of this tick: the gait's (pose, cov) now against the
        # tick of the previous scans (pose and cov must be read at the same instant: se2.increment_cov)
        pose_now, cov_now = self.gait.odometry()
        prev_pose, prev_cov = self._at_last_scans
        self._at_last_scans = (np.array(pose_now, dtype=float), np.array(cov_now, dtype=float))
        cov_w = se2.rotate_cov(se2.increment_cov(prev_pose, prev_cov, pose_now, cov_now), float(self.spawn[2]))
        has_truth = self.truth is not None
        return [ScanEvent(scan=s, odom=self.world_odom(s.stamp), odom_cov=cov_w,
                          truth=self.truth_history.at(s.stamp) if has_truth else None) for s in scans]
