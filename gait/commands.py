"""The gait's commands, as plain frozen dataclasses (walk, stop, servo power, single leg, pattern, posture, lost legs).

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


@dataclass(frozen=True)
class LegLost:
    """Leg 0..7 no longer supports the body: fold it clear and walk on the others (gait/lost_legs.py).

    Taken while standing: a walking robot stops first, folds the leg, then walks on. Repeating it
    changes nothing.
    """

    leg: int


@dataclass(frozen=True)
class LegRestored:
    """Leg 0..7 works again: put it down at neutral and walk on all the working legs (repeating it changes nothing)."""

    leg: int


GaitCommand = Union[Walk, Stop, ServoPower, LegJoints, LegFoot, SetPattern, Posture, LegLost, LegRestored]
GAIT_COMMANDS = (Walk, Stop, ServoPower, LegJoints, LegFoot, SetPattern, Posture, LegLost, LegRestored)

LEG_NAMES = ("L1", "L2", "L3", "L4", "R1", "R2", "R3", "R4")  # legs 0..7, as in the description's servo_map


def leg_index(leg: object) -> int:
    """Leg index 0..7 from an index or a name (L1..L4, R1..R4, any case); ValueError naming the valid ones."""
    if isinstance(leg, str) and leg.strip().upper() in LEG_NAMES:
        return LEG_NAMES.index(leg.strip().upper())
    if isinstance(leg, (int, np.integer)) and not isinstance(leg, bool) and 0 <= int(leg) < 8:
        return int(leg)
    raise ValueError(f"unknown leg {leg!r}; legs are {' '.join(LEG_NAMES)} (or 0..7)")


def is_gait_command(command: object) -> bool:
    """True for the commands the gait engine executes (the rest are the loop's, spider/runtime/vocabulary.py)."""
    return isinstance(command, GAIT_COMMANDS)


def as_vector3(values: object, what: str) -> np.ndarray:
    """A finite (3,) float array or ValueError naming ``what``."""
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be 3 finite numbers, got {values!r}")
    return arr
