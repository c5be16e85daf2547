"""Command files: timed robot commands as text, checked in full before a run starts.

Format (one command per line, ``#`` starts a comment, blank lines are ignored)::

    # t [s]  command
    0        power_on
    1        forward 0.15      # t WORD [SPEED]: SPEED in m/s (rad/s for rotate_*)
    20       0.0 0.0 0.5       # t vx vy wz: body velocity [m/s, m/s, rad/s]
    26.3     stop
    30       goto 1.5 -0.5 1.57  # t goto X Y [YAW]: walk to (X, Y) [m], world frame, ending at YAW [rad]
    60       explore             # t explore: frontier exploration until the map is complete
    70       leg_lost L3         # t leg_lost LEG / t leg_restored LEG: fold a leg and walk on the others (L1..L4, R1..R4)

Times are seconds from the start of the run, non-decreasing; each command is held until the
next line's time. WORD is one of forward, backward, rotate_left, rotate_right, stop, power_on,
power_off (spider/runtime/vocabulary.py). ``goto`` and ``explore`` are loop commands (Goal, Explore): the
command stack hands them to the navigator once, when their line starts, and the navigator walks
while it has a goal. ``leg_lost`` and ``leg_restored`` are gait commands (LegLost, LegRestored):
held like the others, and repeating them changes nothing. A malformed line raises ConfigError
naming the file and line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from spider.errors import ConfigError
from spider.runtime.vocabulary import (
    LEG_NAMES, WORDS, Command, Explore, Goal, LegLost, LegRestored, Walk, leg_index, parse_word,
)

FORMS = (f"'t vx vy wz', 't WORD [SPEED]' with WORD one of {', '.join(WORDS)}, 't goto X Y [YAW]', 't explore' "
         "or 't leg_lost|leg_restored LEG'")
_LEG_WORDS = {"leg_lost": LegLost, "leg_restored": LegRestored}


@dataclass(frozen=True)
class TimedCommand:
    """A command that starts at ``t_s`` and is held until the next one."""

    t_s: float  # [s] from the start of the run
    command: Command
    line: int  # 1-based line number in its file


def _number(text: str) -> float | None:
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def parse_line(text: str) -> tuple[float, Command] | None:
    """One line -> (t, command), None for a blank or comment line; ValueError says what is wrong."""
    fields = text.split("#", 1)[0].split()
    if not fields:
        return None
    t = _number(fields[0])
    if t is None or t < 0:
        raise ValueError(f"the time '{fields[0]}' is not a number of seconds >= 0")
    rest = fields[1:]
    if not rest:
        raise ValueError("a time without a command")
    word = rest[0].lower()
    if word == "goto":
        values = [_number(f) for f in rest[1:]]
        if len(values) not in (2, 3) or any(v is None for v in values):
            raise ValueError("goto takes X Y [m] and an optional YAW [rad], all finite numbers")
        return t, Goal(values[0], values[1], values[2] if len(values) == 3 else None)
    if word in _LEG_WORDS:
        if len(rest) != 2:
            raise ValueError(f"{word} takes one leg name ({' '.join(LEG_NAMES)})")
        try:
            return t, _LEG_WORDS[word](leg_index(rest[1]))
        except ValueError as exc:
            raise ValueError(f"{word}: {exc}") from None
    if word == "explore":
        if len(rest) != 1:
            raise ValueError("explore takes no value")
        return t, Explore()
    if len(rest) == 3 and all(_number(f) is not None for f in rest):
        vx, vy, wz = (float(f) for f in rest)
        return t, Walk(vx=vx, vy=vy, wz=wz)
    if rest[0].lower() in WORDS and len(rest) <= 2:
        value = None
        if len(rest) == 2:
            value = _number(rest[1])
            if value is None:
                raise ValueError(f"the speed '{rest[1]}' is not a finite number")
        try:
            return t, parse_word(rest[0], value)
        except ConfigError as exc:
            raise ValueError(str(exc)) from exc
    if _number(rest[0]) is not None:
        raise ValueError(f"a velocity needs exactly three finite numbers vx vy wz, got {len(rest)} fields")
    if rest[0].lower() in WORDS:
        raise ValueError(f"'{rest[0]}' takes at most one value")
    raise ValueError(f"unknown command '{rest[0]}'")


def parse_commands(text: str, source: str = "<commands>") -> list[TimedCommand]:
    """All commands of a command file's text; ConfigError names ``source`` and the bad line."""
    commands: list[TimedCommand] = []
    for number, line in enumerate(text.splitlines(), start=1):
        try:
            parsed = parse_line(line)
        except ValueError as exc:
            raise ConfigError(f"{source}, line {number}: {exc}: {line.strip()!r}; expected {FORMS}") from None
        if parsed is None:
            continue
        t, command = parsed
        if commands and t < commands[-1].t_s:
            raise ConfigError(
                f"{source}, line {number}: time {t:g} s is before the previous line's {commands[-1].t_s:g} s; times must not decrease"
            )
        commands.append(TimedCommand(t, command, number))
    if not commands:
        raise ConfigError(f"{source}: no commands; expected lines like {FORMS}")
    return commands


def load_command_file(path: str | Path) -> list[TimedCommand]:
    """Read and check a command file."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"command file not found: {p}")
    return parse_commands(p.read_text(), source=str(p))
