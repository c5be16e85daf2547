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

import numba
import numpy as np


@numba.njit(cache=True, fastmath=True)
def _move(particles, noise, bearing, d_trans, d_rot, sd_trans, sd_rot, sd_strafe):  # noqa: ANN001
    """One pass: each particle moves along its own bearing with its noise draws (3, N)."""
    n = particles.shape[0]
    out = np.empty_like(particles)
    two_pi = 2.0 * math.pi
    for i in range(n):
        b = bearing + particles[i, 2]
        cb, sb = math.cos(b), math.sin(b)
        trans = d_trans + noise[0, i] * sd_trans
        strafe = noise[2, i] * sd_strafe
        out[i, 0] = particles[i, 0] + trans * cb + strafe * sb
        out[i, 1] = particles[i, 1] + trans * sb - strafe * cb
        yaw = particles[i, 2] + d_rot + noise[1, i] * sd_rot + math.pi
        out[i, 2] = yaw - two_pi * math.floor(yaw / two_pi) - math.pi
    return out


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
        if n == 0:
            return particles.copy()
        sd_trans = math.sqrt(self.alpha3 * d_trans**2 + self.alpha1 * d_rot**2)
        sd_rot = math.sqrt(self.alpha4 * d_rot**2 + self.alpha2 * d_trans**2)
        sd_strafe = math.sqrt(self.alpha1 * d_rot**2 + self.alpha5 * d_trans**2)
        # bearing of the increment in the robot's old frame, applied in each particle's frame
        bearing = math.atan2(dy, dx) - float(odom_old[2]) if d_trans > 1e-12 else 0.0
        noise = rng.standard_normal((3, n))  # the same draws as three rng.normal(0, 1, n): trans, rot, strafe
        return _move(np.ascontiguousarray(particles, dtype=np.float64), noise, bearing, d_trans, d_rot, sd_trans, sd_rot, sd_strafe)
