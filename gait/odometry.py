"""Gait odometry: the body twist the gait executed, integrated into an SE(2) pose with a growing covariance.

A legged robot has no wheel encoders; this is the commanded motion after the engine's limits,
a weak motion prior for SLAM. Noise model (per step, in the body frame, like wheel-odometry
models): translation variance grows with distance travelled, heading variance with distance and
with the angle turned. Propagated as P <- F P F^T + G Q G^T.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import math

import numpy as np

from se2 import wrap1


@dataclass
class GaitOdometry:
    """SE(2) pose (x, y, yaw) of the body in the start frame and its covariance (3, 3)."""

    sigma_xy_per_sqrt_m: float = 0.05  # along/across track std after 1 m [m / sqrt(m)]
    sigma_yaw_per_sqrt_m: float = 0.05  # heading std from walking 1 m [rad / sqrt(m)]
    sigma_yaw_per_sqrt_rad: float = 0.1  # heading std after turning 1 rad [rad / sqrt(rad)]
    pose: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (3,) [m, m, rad]
    cov: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # (3, 3)
    distance_m: float = 0.0
    turned_rad: float = 0.0

    def integrate(self, twist: np.ndarray, dt: float) -> None:
        """Add the body motion of twist (vx, vy, wz) [m/s, m/s, rad/s] over dt [s]."""
        vx, vy, wz = np.asarray(twist, dtype=float).tolist()
        dx, dy, dth = vx * dt, vy * dt, wz * dt
        x, y, th = self.pose.tolist()
        mid = th + 0.5 * dth  # midpoint heading
        c, s = math.cos(mid), math.sin(mid)
        self.pose = np.array([x + c * dx - s * dy, y + s * dx + c * dy, wrap1(th + dth)])
        ds, da = math.hypot(dx, dy), abs(dth)
        if ds == 0.0 and da == 0.0:
            return
        # F = I with (a, b) in the last column (d pose / d yaw). Q's translation block is isotropic, so the
        # rotation G of the body-frame noise leaves it unchanged: G Q G^T = Q. Written out on the six
        # entries of the symmetric P (scalar math: 3x3 matrix products cost ten times more in numpy).
        a, b = -s * dx - c * dy, c * dx - s * dy
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = self.cov.tolist()
        q_xy = self.sigma_xy_per_sqrt_m**2 * ds
        q_yaw = self.sigma_yaw_per_sqrt_m**2 * ds + self.sigma_yaw_per_sqrt_rad**2 * da
        c02, c12 = p02 + a * p22, p12 + b * p22  # (F P F^T)[0, 2] and [1, 2]
        c00 = p00 + a * p02 + a * c02 + q_xy
        c01 = p01 + b * p02 + a * c12
        c11 = p11 + b * p12 + b * c12 + q_xy
        self.cov = np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, p22 + q_yaw]])
        self.distance_m += ds
        self.turned_rad += da
