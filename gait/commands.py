"""The gait's commands, as plain frozen dataclasses (walk, stop, servo power, single leg, pattern, posture).

Every command source (command files, keyboard, link, navigator) produces these and the gait engine
consumes them. They live in the gait layer so that gait never imports spider (docs/design.md layers);
the loop's own commands (goals, mapping, lidar mode, pose) are in spider/runtime/vocabulary.py,
which re-exports these beside them as the robot's one vocabulary.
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


GaitCommand = Union[Walk, Stop, ServoPower, LegJoints, LegFoot, SetPattern, Posture]
GAIT_COMMANDS = (Walk, Stop, ServoPower, LegJoints, LegFoot, SetPattern, Posture)


def is_gait_command(command: object) -> bool:
    """True for the commands the gait engine executes (the rest are the loop's, spider/runtime/vocabulary.py)."""
    return isinstance(command, GAIT_COMMANDS)


def as_vector3(values: object, what: str) -> np.ndarray:
    """A finite (3,) float array or ValueError naming ``what``."""
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be 3 finite numbers, got {values!r}")
    return arr
