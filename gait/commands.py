"""The one command vocabulary of the robot, as plain frozen dataclasses (re-exported by spider.runtime.vocabulary).

Every command source (command files, keyboard, link, planner) produces these; the gait engine
consumes them. They live in the gait layer so that gait never imports spider (DESIGN.md layers).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import numpy as np


@dataclass(frozen=True)
class Walk:
    """Walk with a body twist: forward vx [m/s], left vy [m/s], counter-clockwise wz [rad/s]."""

    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0


@dataclass(frozen=True)
class Stop:
    """Finish the cycle and put all eight feet down at neutral."""


@dataclass(frozen=True)
class ServoPower:
    """Servo power on or off (off: the robot goes limp; on: it stands up from lying)."""

    on: bool


@dataclass(frozen=True)
class LegJoints:
    """Drive one leg (0..7) to joint angles q3 (coxa, femur, tibia) [rad]; the other seven stand."""

    leg: int
    q3: tuple[float, float, float]


@dataclass(frozen=True)
class LegFoot:
    """Drive one leg's foot centre (0..7) to xyz_body [m] in the body frame; the other seven stand."""

    leg: int
    xyz_body: tuple[float, float, float]


@dataclass(frozen=True)
class SetPattern:
    """Switch the gait pattern (tetrapod, ripple, wave), also while walking."""

    name: str


@dataclass(frozen=True)
class Posture:
    """Body height of the coxa axes above ground [m] and lean: roll, pitch [rad]."""

    height_m: float
    roll: float = 0.0
    pitch: float = 0.0


# ---- commands for the loop, not the gait: one vocabulary for every source (DESIGN.md) ----------
# The gait engine never sees these; the command stack (spider/runtime/command_source.py) hands them to
# the part that acts on them: goals to the navigator, mapping/lidar/pose to the loop's handlers.


@dataclass(frozen=True)
class Goal:
    """Walk to (x, y) [m] in the world/map frame; ``yaw`` [rad] the heading to end in (None: any)."""

    x: float
    y: float
    yaw: float | None = None


@dataclass(frozen=True)
class Explore:
    """Explore the unknown building until no frontier worth visiting is left, then return to the start."""


@dataclass(frozen=True)
class CancelGoal:
    """Drop the navigator's goal or exploration (the robot stands)."""


@dataclass(frozen=True)
class SetMapping:
    """Feed scans to SLAM (on) or not (off): the original's start/stop mapping."""

    on: bool


@dataclass(frozen=True)
class LidarMode:
    """Lidar motor rate [Hz revolutions] (None: leave) and the sector kept, [start, end] [rad] CCW in the sensor frame
    (None: full 360 deg). The real device always streams 360 deg; the sector is cut in software."""

    rate_hz: float | None = None
    sector: tuple[float, float] | None = None


@dataclass(frozen=True)
class SetPose:
    """Tell localisation where the robot is: (x, y, yaw) [m, m, rad], world frame (RViz's 2D pose estimate)."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class GlobalLocalize:
    """Forget the pose and localise globally (particles spread over the free space of the map)."""


GaitCommand = Union[Walk, Stop, ServoPower, LegJoints, LegFoot, SetPattern, Posture]
LoopCommand = Union[Goal, Explore, CancelGoal, SetMapping, LidarMode, SetPose, GlobalLocalize]
Command = Union[GaitCommand, LoopCommand]
GAIT_COMMANDS = (Walk, Stop, ServoPower, LegJoints, LegFoot, SetPattern, Posture)
LOOP_COMMANDS = (Goal, Explore, CancelGoal, SetMapping, LidarMode, SetPose, GlobalLocalize)


def is_gait_command(command: object) -> bool:
    """True for the commands the gait engine executes (the rest are events for the loop)."""
    return isinstance(command, GAIT_COMMANDS)


def as_vector3(values: object, what: str) -> np.ndarray:
    """A finite (3,) float array or ValueError naming ``what``."""
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be 3 finite numbers, got {values!r}")
    return arr
