"""The robot contract: what the gait, SLAM and control loop see of any backend (DESIGN.md).

Small on purpose. Sim-only extras (ground-truth pose, contact forces) live on the sim class.
Backends: ``spider_sim.SimRobot`` (MuJoCo), ``spider_real`` (PCA9685 + RPLidar), the UDP link.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from spider.description import RobotDescription


@dataclass(frozen=True)
class LidarScan:
    """One lidar revolution, in the sensor frame (x forward, y left, z up; angles CCW)."""

    stamp: float  # robot time of the first sample [s]
    angles: np.ndarray  # (N,) [rad], CCW, ascending
    ranges: np.ndarray  # (N,) [m], NaN where there was no return
    offsets: np.ndarray  # (N,) [s] since stamp, per sample (the head turns while the body moves)
    quality: np.ndarray  # (N,) uint8, RPLidar-style 0..63

    def __post_init__(self) -> None:
        n = self.angles.shape
        if self.ranges.shape != n or self.offsets.shape != n or self.quality.shape != n or len(n) != 1:
            raise ValueError("LidarScan arrays must all be 1-D and of the same length")


@runtime_checkable
class Robot(Protocol):
    """A spider the stack can drive: the sim, the real robot, or the real robot over the link."""

    description: RobotDescription

    def now(self) -> float:
        """Robot clock [s]: sim time in the sim, monotonic time on the robot."""
        ...

    def sleep_until(self, t: float) -> None:
        """Sim: step physics up to ``t``. Real: sleep until the clock reads ``t``."""
        ...

    def set_servo_power(self, on: bool) -> None:
        """Off = no torque (PCA9685 full-off on every channel; actuators off in the sim)."""
        ...

    def command_joints(self, q: np.ndarray) -> None:
        """Joint targets (8, 3) [rad]; clamped by the servo layer, NaN raises JointTargetError."""
        ...

    def scans(self) -> list[LidarScan]:
        """Complete revolutions since the last call, oldest first."""
        ...

    def close(self) -> None:
        """Power the servos down and release the backend."""
        ...
