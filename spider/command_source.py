"""Where the loop's commands come from: a command file, a built-in route, or the keyboard.

Every source answers ``command(t)`` with the command held at robot time ``t`` (seconds since the
run started) and tells the loop whether mapping is on and whether it wants the run to end.
"""

from __future__ import annotations

import bisect
import os
import select
import sys
import termios
import tty
from pathlib import Path
from typing import Iterable, Protocol

from spider.command_file import TimedCommand, load_command_file
from spider.errors import ConfigError
from spider.paths import ROUTES_DIR
from spider.teleop_keys import TeleopState
from spider.vocabulary import Command, ServoPower, Stop, Walk


class CommandSource(Protocol):
    """What the control loop reads every tick."""

    mapping: bool  # feed scans to SLAM
    done: bool  # the source asks the run to end

    def command(self, t: float) -> Command: ...


def builtin_routes() -> list[str]:
    """Names of the routes shipped in spider/routes/, sorted."""
    return sorted(p.stem for p in ROUTES_DIR.glob("*.txt"))


def route_path(name: str) -> Path:
    """The file of a built-in route; ConfigError names the built-in routes."""
    path = ROUTES_DIR / f"{name}.txt"
    if not path.is_file():
        raise ConfigError(f"unknown route '{name}'; built-in routes: {', '.join(builtin_routes())}")
    return path


class ScriptSource:
    """Commands from a command file: each held from its time until the next line's."""

    def __init__(self, commands: list[TimedCommand], name: str = "<commands>") -> None:
        if not commands:
            raise ConfigError(f"{name}: no commands")
        self.commands = commands
        self.name = name
        self._times = [c.t_s for c in commands]
        self.mapping = True
        self.done = False

    @classmethod
    def from_file(cls, path: str | Path) -> "ScriptSource":
        return cls(load_command_file(path), name=str(path))

    @classmethod
    def from_route(cls, name: str) -> "ScriptSource":
        return cls(load_command_file(route_path(name)), name=f"route {name}")

    @property
    def end_s(self) -> float:
        """Time of the last line [s]: the default length of a run."""
        return self._times[-1]

    def command(self, t: float) -> Command:
        i = bisect.bisect_right(self._times, t) - 1
        return Stop() if i < 0 else self.commands[i].command


class KeyboardSource:
    """Commands from keys (teleop_twist_keyboard layout, spider/teleop_keys.py)."""

    def __init__(self, keys: "KeyReader", state: TeleopState | None = None, echo=None) -> None:
        self.keys = keys
        self.state = state or TeleopState()
        self.echo = echo  # callable(str) for what a key did, or None
        self._power = self.state.power
        self.status = "keys: i , j l k  q z  p P  r R  Ctrl-C"  # what the last key did

    @property
    def mapping(self) -> bool:
        return self.state.mapping

    @property
    def done(self) -> bool:
        return self.state.quit

    def command(self, t: float) -> Command:
        for key in self.keys.poll(t):
            self.status = self.state.press(key)
            if self.echo is not None:
                self.echo(self.status)
        if self.state.power != self._power or not self.state.power:  # a power switch, or limp
            self._power = self.state.power
            return ServoPower(self.state.power)
        v = (self.state.vx, self.state.vy, self.state.wz)
        return Walk(*v) if any(v) else Stop()


class KeyReader(Protocol):
    def poll(self, t: float) -> list[str]: ...


class ScriptedKeys:
    """An injected key stream: (robot time [s], key) pairs, delivered once their time has come."""

    def __init__(self, presses: Iterable[tuple[float, str]]) -> None:
        self._presses = sorted(presses, key=lambda p: p[0])
        self._next = 0

    def poll(self, t: float) -> list[str]:
        out = []
        while self._next < len(self._presses) and self._presses[self._next][0] <= t:
            out.append(self._presses[self._next][1])
            self._next += 1
        return out


class TerminalKeys:
    """Keys from a terminal in raw mode (non-blocking reads); restores the terminal on close."""

    def __init__(self, fd: int | None = None) -> None:
        self.fd = sys.stdin.fileno() if fd is None else fd
        if not os.isatty(self.fd):
            raise ConfigError("teleop needs a terminal on stdin (keys are read in raw mode)")
        self._saved = termios.tcgetattr(self.fd)
        tty.setraw(self.fd)

    def poll(self, t: float) -> list[str]:
        keys = []
        while select.select([self.fd], [], [], 0)[0]:
            data = os.read(self.fd, 32)
            if not data:
                keys.append("\x04")
                break
            keys.extend(data.decode("utf-8", "replace"))
        return keys

    def close(self) -> None:
        termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
