"""Limits on the body twist command: speed, yaw rate, stride, swing speed, acceleration.

The stride limit keeps every foot within reach (+-max_stride/2 about neutral). The swing-speed
limit is what the servos can follow: a swing covers the stance stroke in (1 - duty) / duty of the
stance time, so patterns with a long stance (wave, duty 7/8) must walk slowly.
"""

from __future__ import annotations

import math

import numpy as np

from gait.foot_trajectory import foot_velocity
from gait.params import GaitParams


def limit_twist(target: np.ndarray, neutral_xy: np.ndarray, duty: float, cycle_time_s: float, p: GaitParams) -> np.ndarray:
    """Twist (vx, vy, wz) within all limits; scaled as a whole so it keeps its direction and curvature."""
    t = np.asarray(target, dtype=float).copy()
    speed = float(np.hypot(t[0], t[1]))
    if speed > p.max_speed_mps:
        t[:2] *= p.max_speed_mps / speed
    t[2] = float(np.clip(t[2], -p.max_yaw_rate_rad_s, p.max_yaw_rate_rad_s))
    foot_speed = float(np.linalg.norm(foot_velocity(neutral_xy, t), axis=1).max())  # fastest foot [m/s]
    if foot_speed < 1e-9:
        return t
    stride = foot_speed * duty * cycle_time_s
    swing_speed = foot_speed * duty / (1.0 - duty)  # mean foot speed over the body in swing
    return t * min(1.0, p.max_stride_m / stride, p.max_swing_speed_mps / swing_speed)


def slew_twist(current: np.ndarray, want: np.ndarray, dt: float, p: GaitParams) -> np.ndarray:
    """``current`` moved towards ``want`` within the linear and yaw acceleration limits over ``dt`` [s]."""
    (vx, vy, wz), (want_vx, want_vy, want_wz) = np.asarray(current, dtype=float).tolist(), np.asarray(want, dtype=float).tolist()
    dvx, dvy = want_vx - vx, want_vy - vy
    n, step = math.hypot(dvx, dvy), p.max_accel_mps2 * dt
    if n > step:
        dvx, dvy = dvx * (step / n), dvy * (step / n)
    yaw_step = p.max_yaw_accel_rad_s2 * dt
    return np.array([vx + dvx, vy + dvy, wz + min(max(want_wz - wz, -yaw_step), yaw_step)])
