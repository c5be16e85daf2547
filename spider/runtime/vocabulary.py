"""The robot's one command vocabulary for every source, plus the original station's words.

The gait's commands live in gait/commands.py (the gait layer must not import spider) and are
re-exported here beside the loop's own commands (goals, mapping, lidar mode, pose), which only the
loop, the navigator and the estimators act on. The station's words (forward, backward, rotate_left, rotate_right, stop,
power_on, power_off) are constructors; ``parse_word`` turns a command-file word into a command.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

from gait.commands import (
    GAIT_COMMANDS, LEG_NAMES, GaitCommand, LegFoot, LegJoints, LegLost, LegRestored, Posture, ServoPower, SetPattern, Stop,
    Walk, is_gait_command, leg_index,
)
from spider.errors import ConfigError

__all__ = [
    "Command", "GaitCommand", "LoopCommand", "GAIT_COMMANDS", "LOOP_COMMANDS", "is_gait_command",
    "LegFoot", "LegJoints", "LegLost", "LegRestored", "LEG_NAMES", "leg_index", "Posture", "ServoPower", "SetPattern",
    "Stop", "Walk",
    "Goal", "Explore", "CancelGoal", "SetMapping", "LidarMode", "SetPose", "GlobalLocalize",
    "forward", "backward", "rotate_left", "rotate_right", "stop", "power_on", "power_off",
    "parse_word", "WORDS", "DEFAULT_SPEED_MPS", "DEFAULT_RATE_RAD_S",
]

# ---- commands for the loop, not the gait ------------------------------------------------------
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


LoopCommand = Union[Goal, Explore, CancelGoal, SetMapping, LidarMode, SetPose, GlobalLocalize]
Command = Union[GaitCommand, LoopCommand]
LOOP_COMMANDS = (Goal, Explore, CancelGoal, SetMapping, LidarMode, SetPose, GlobalLocalize)

DEFAULT_SPEED_MPS = 0.1  # walking speed of a word given without a value [m/s]
DEFAULT_RATE_RAD_S = 0.5  # turning rate of a word given without a value [rad/s]


def forward(speed: float = DEFAULT_SPEED_MPS) -> Walk:
    """Walk straight ahead at ``speed`` [m/s]."""
    return Walk(vx=abs(float(speed)))


def backward(speed: float = DEFAULT_SPEED_MPS) -> Walk:
    """Walk straight back at ``speed`` [m/s]."""
    return Walk(vx=-abs(float(speed)))


def rotate_left(rate: float = DEFAULT_RATE_RAD_S) -> Walk:
    """Turn in place counter-clockwise at ``rate`` [rad/s]."""
    return Walk(wz=abs(float(rate)))


def rotate_right(rate: float = DEFAULT_RATE_RAD_S) -> Walk:
    """Turn in place clockwise at ``rate`` [rad/s]."""
    return Walk(wz=-abs(float(rate)))


def stop() -> Stop:
    """Finish the cycle and stand at neutral."""
    return Stop()


def power_on() -> ServoPower:
    """Servo power on (the robot stands up)."""
    return ServoPower(True)


def power_off() -> ServoPower:
    """Servo power off (the robot goes limp)."""
    return ServoPower(False)


_WITH_VALUE = {"forward": forward, "backward": backward, "rotate_left": rotate_left, "rotate_right": rotate_right}
_PLAIN = {"stop": stop, "power_on": power_on, "power_off": power_off}
WORDS = tuple(_WITH_VALUE) + tuple(_PLAIN)


def parse_word(word: str, value: float | None = None) -> Command:
    """A command from a station word and an optional value (speed [m/s] or rate [rad/s])."""
    key = str(word).strip().lower()
    if key in _WITH_VALUE:
        if value is None:
            return _WITH_VALUE[key]()
        try:
            v = float(value)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"'{word}' takes a number (speed m/s or rate rad/s), got {value!r}") from exc
        if v != v or v in (float("inf"), float("-inf")):
            raise ConfigError(f"'{word}' takes a finite number, got {value!r}")
        return _WITH_VALUE[key](v)
    if key in _PLAIN:
        if value is not None:
            raise ConfigError(f"'{word}' takes no value, got {value!r}")
        return _PLAIN[key]()
    raise ConfigError(f"unknown command word '{word}'; valid words: {', '.join(WORDS)}")
