"""The one definition of a fall, used by the control loop, the walking tests and the gait benchmarks.

A spider has fallen when its body origin (the coxa axes' plane) is nearer the floor than
``FALL_HEIGHT_M`` or the body is rolled or pitched by more than ``FALL_TILT_RAD``. The loop only
counts a fall while the servos are powered and the gait has reached its standing height (lying
down on purpose is not a fall); that condition is the caller's, this is the geometry.

The Gymnasium envs' episode end is not this: like Ant-v5 they end an episode on configurable
``healthy_z_range`` / ``max_tilt_rad`` keyword arguments (spider_sim/envs/reward.py ``healthy``),
a training setting a researcher tunes, so it stays there; their defaults are looser than a fall.
"""

from __future__ import annotations

import numpy as np

FALL_HEIGHT_M = 0.06  # body origin below this: the robot is down (standing: about 0.11 m)
FALL_TILT_RAD = float(np.deg2rad(20.0))  # |roll| or |pitch| above this: tipped over


def fallen(height_m: float, roll_rad: float, pitch_rad: float) -> bool:
    """One sample: body height [m] above the floor and roll, pitch [rad]."""
    return bool(height_m < FALL_HEIGHT_M or max(abs(roll_rad), abs(pitch_rad)) > FALL_TILT_RAD)


def fell(height_m: np.ndarray, rpy: np.ndarray) -> bool:
    """A trace: heights (N,) [m] and roll, pitch, yaw (N, 3) [rad]; True if any sample is a fall."""
    h, a = np.asarray(height_m, float), np.asarray(rpy, float).reshape(-1, 3)
    return bool(np.any(h < FALL_HEIGHT_M) or np.any(np.abs(a[:, :2]) > FALL_TILT_RAD))
