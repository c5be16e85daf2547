"""The refined pose fused over scans: a three-state Kalman filter over scan-to-map matches.

A scan match against the map is exact on average but jitters from scan to scan (a few map cells
decide which line a point snaps to); the motion between scans is known better than that. Between
two scans the refined pose is predicted (amcl.py: the odometry increment, replaced by the match
against the last scans, local_window.py, when that succeeds; covariance grown by ``OdometryNoise``,
the prediction's noise), then corrected by the map match, whose covariance is the inverse of its Fisher
information (slam/refine.py's match_information: sum of J^T J of the point-to-line residuals) times
an effective point variance. The effective variance is larger than a lidar's range noise: the
points' errors are correlated (the map's walls are rasterised), so a few hundred points do not
pin the pose down a few hundred times better than one. Where the scan constrains a direction
poorly (a corridor's axis) the information is small and the odometry carries it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import se2


@dataclass(frozen=True)
class OdometryNoise:
    """Standard deviation of a predicted increment: per metre / radian moved, and per step (defaults:
    AmclConfig's fuse_* for a prediction by the local window; Intel wheel odometry alone is far worse)."""

    trans_per_m: float = 0.01  # [m / m]
    rot_per_rad: float = 0.01  # [rad / rad]
    rot_per_m: float = 0.002  # [rad / m]
    trans_floor_m: float = 0.002  # [m] per step (a standing robot's match still jitters)
    rot_floor_rad: float = 0.0005  # [rad] per step

    def cov(self, step: np.ndarray) -> np.ndarray:
        """Covariance (3, 3) of the increment ``step`` (3,) in the frame it starts from."""
        d, r = math.hypot(step[0], step[1]), abs(step[2])
        st = self.trans_per_m * d + self.trans_floor_m
        sr = self.rot_per_rad * r + self.rot_per_m * d + self.rot_floor_rad
        return np.diag([st**2, st**2, sr**2])


def predict(pose: np.ndarray, cov: np.ndarray, step: np.ndarray, noise: OdometryNoise) -> tuple[np.ndarray, np.ndarray]:
    """(pose ⊕ step, its covariance) in the world frame: P' = J P J^T + R(yaw) Q R(yaw)^T."""
    out = se2.compose(pose, step)
    j = np.array([[1.0, 0.0, -(out[1] - pose[1])], [0.0, 1.0, out[0] - pose[0]], [0.0, 0.0, 1.0]])
    return out, j @ cov @ j.T + se2.rotate_cov(noise.cov(step), float(pose[2]))


def correct(pose: np.ndarray, cov: np.ndarray, measured: np.ndarray, info: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kalman update of (pose, cov) by a direct measurement of the pose with information ``info`` (3, 3)
    (world frame): x = x + K (z - x), K = P (P + R)^-1 written in information form, (P^-1 + R^-1)^-1 R^-1."""
    innovation = np.asarray(measured, dtype=float) - pose
    innovation[2] = se2.wrap1(float(innovation[2]))
    cov_post = np.linalg.inv(np.linalg.inv(cov) + info)
    out = pose + cov_post @ info @ innovation
    out[2] = se2.wrap1(float(out[2]))
    return out, 0.5 * (cov_post + cov_post.T)
