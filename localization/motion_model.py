"""Omnidirectional motion model: move every particle by the odometry increment, with noise.

Nav2's ``nav2_amcl::OmniMotionModel`` (Thrun et al., "Probabilistic Robotics", sec. 5.4, adapted to
a holonomic base), kept bit-for-bit in its formulas so Nav2 alpha tunings carry over. For an
odometry increment of translation t (in the odometry frame) and rotation r:

    sd_trans  = sqrt(alpha3 t^2 + alpha1 r^2)
    sd_rot    = sqrt(alpha4 r^2 + alpha2 t^2)
    sd_strafe = sqrt(alpha1 r^2 + alpha5 t^2)

and each particle moves t + N(sd_trans) along the bearing of the increment in its own frame,
N(sd_strafe) across it, and turns r + N(sd_rot). (Nav2 uses alpha1 in the translation and strafe
terms, alpha4 in the rotation term; the names below follow that code, not its comments.)
A walker has no wheel encoders: the gait's commanded twist is the odometry, hence Nav2's rather
generous default alphas.
"""

from __future__ import annotations

import math

import numpy as np


class OmniMotionModel:
    """Samples particle poses after an odometry increment (Nav2 alpha1..alpha5)."""

    def __init__(self, alpha1: float = 0.2, alpha2: float = 0.2, alpha3: float = 0.2, alpha4: float = 0.2,
                 alpha5: float = 0.2) -> None:
        self.alpha1, self.alpha2, self.alpha3, self.alpha4, self.alpha5 = alpha1, alpha2, alpha3, alpha4, alpha5

    def move(self, particles: np.ndarray, odom_old: np.ndarray, odom_new: np.ndarray,
             rng: np.random.Generator) -> np.ndarray:
        """Particles (N, 3) after the robot moved from ``odom_old`` to ``odom_new`` (odometry frame poses (3,))."""
        dx, dy = float(odom_new[0] - odom_old[0]), float(odom_new[1] - odom_old[1])
        d_rot = math.atan2(math.sin(odom_new[2] - odom_old[2]), math.cos(odom_new[2] - odom_old[2]))
        d_trans = math.hypot(dx, dy)
        n = len(particles)
        sd_trans = math.sqrt(self.alpha3 * d_trans**2 + self.alpha1 * d_rot**2)
        sd_rot = math.sqrt(self.alpha4 * d_rot**2 + self.alpha2 * d_trans**2)
        sd_strafe = math.sqrt(self.alpha1 * d_rot**2 + self.alpha5 * d_trans**2)
        # bearing of the increment in the robot's old frame, applied in each particle's frame
        bearing = math.atan2(dy, dx) - float(odom_old[2]) if d_trans > 1e-12 else 0.0
        b = bearing + particles[:, 2]
        cb, sb = np.cos(b), np.sin(b)
        trans = d_trans + rng.normal(0.0, 1.0, n) * sd_trans
        rot = d_rot + rng.normal(0.0, 1.0, n) * sd_rot
        strafe = rng.normal(0.0, 1.0, n) * sd_strafe
        out = np.empty_like(particles)
        out[:, 0] = particles[:, 0] + trans * cb + strafe * sb
        out[:, 1] = particles[:, 1] + trans * sb - strafe * cb
        out[:, 2] = np.mod(particles[:, 2] + rot + np.pi, 2 * np.pi) - np.pi
        return out
