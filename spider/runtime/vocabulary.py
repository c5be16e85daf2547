"""The robot's one command vocabulary for every source, plus the original station's words.

The dataclasses live in gait/commands.py (the gait layer must not import spider) and are
re-exported here. The station's words (forward, backward, rotate_left, rotate_right, stop,
power_on, power_off) are constructors; ``parse_word`` turns a command-file word into a command.
"""

from __future__ import annotations

from gait.commands import (
    GAIT_COMMANDS, LOOP_COMMANDS, CancelGoal, Command, Explore, GaitCommand, GlobalLocalize, Goal, LegFoot, LegJoints,
    LidarMode, LoopCommand, Posture, ServoPower, SetMapping, SetPattern, SetPose, Stop, Walk, is_gait_command,
)
from spider.errors import ConfigError

__all__ = [
    "Command", "GaitCommand", "LoopCommand", "GAIT_COMMANDS", "LOOP_COMMANDS", "is_gait_command",
    "LegFoot", "LegJoints", "Posture", "ServoPower", "SetPattern", "Stop", "Walk",
    "Goal", "Explore", "CancelGoal", "SetMapping", "LidarMode", "SetPose", "GlobalLocalize",
    "forward", "backward", "rotate_left", "rotate_right", "stop", "power_on", "power_off",
    "parse_word", "WORDS", "DEFAULT_SPEED_MPS", "DEFAULT_RATE_RAD_S",
]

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
