"""The robot contract: what the gait, SLAM and control loop see of any backend (DESIGN.md).

Small on purpose. Sim-only extras (ground-truth pose, contact forces) live on the sim class.
Backends: ``spider_sim.SimRobot`` (MuJoCo), ``spider_real`` (PCA9685 + RPLidar), the UDP link.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from spider.robot.description import RobotDescription

CONTROL_RATE_HZ = 50.0  # the control tick's rate: one PCA9685 PWM frame at 50 Hz, one joint target per frame
TICK_S = 1.0 / CONTROL_RATE_HZ  # the 20 ms tick every loop, drive, env and link uses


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


@dataclass(frozen=True)
class LidarModeInfo:
    """The lidar mode in force, as a backend reports it (the panel shows it)."""

    rate_hz: float  # revolutions per second [Hz] (measured on the real sensor once it has turned)
    sector: tuple[float, float] | None  # [start, end] [rad] CCW in the sensor frame; None = 360 deg
    samples_per_rev: int  # samples per whole revolution, before the sector cut
    adjustable: bool  # can the rate be set on this backend/model
    note: str = ""  # why not, or what limits it, for a person

    def as_dict(self) -> dict:
        """Plain types for status messages and JSON."""
        return {"rate_hz": float(self.rate_hz), "sector": None if self.sector is None else [float(v) for v in self.sector],
                "samples_per_rev": int(self.samples_per_rev), "adjustable": bool(self.adjustable), "note": self.note}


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

    # Optional capabilities (not part of the runtime check): LidarModeControl, BackendStatus below.


@runtime_checkable
class LidarModeControl(Protocol):
    """Optional on a Robot: scan rate and sector at run time (the loop calls it on a LidarMode command).

    Backends: SimRobot, RealRobot (rate on RPLidar A2/A3 only), StationRobot (over the link).
    ``isinstance(robot, LidarModeControl)`` tells whether a backend has it.
    """

    def set_lidar_mode(self, rate_hz: float | None, sector: tuple[float, float] | None) -> LidarModeInfo:
        """Motor rate [Hz] (None: leave as is) and the sector kept, [start, end] [rad] CCW in the
        sensor frame, running CCW from start to end, may wrap through +-pi (None: full 360 deg).
        Raises ConfigError (nothing changes) for a rate outside the motor's range, a non-finite or
        too narrow sector, or a rate on a sensor whose rate is fixed (RPLidar A1). Returns the
        mode now in force; the next scans() come in it (a revolution under way when the rate
        changes is dropped). Over the link (StationRobot) it returns the mode asked for at once and
        the robot's status confirms it (``lidar_mode()``): the loop never waits on the network."""
        ...

    def lidar_mode(self) -> LidarModeInfo:
        """The mode in force (rate, sector, samples per revolution, adjustable, note)."""
        ...


@runtime_checkable
class BackendStatus(Protocol):
    """Optional on a Robot: counters and health of the backend (the link's drops, the real robot's lidar).

    Backends: RealRobot, StationRobot (over the link). The loop reads it about once a second into
    ``Snapshot.status["backend"]``.
    """

    def status(self) -> dict:
        """Plain types only (they go to JSON and the station)."""
        ...
