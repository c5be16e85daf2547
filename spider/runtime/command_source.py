"""Where the loop's commands come from: command files, routes, keyboard, the station, the navigator.

Every source answers ``command(t)`` with the command it holds at robot time ``t`` (seconds since
the run started), or None when it has no opinion, and says with ``done`` whether it wants the run
to end. A source may also have ``events() -> list[LoopCommand]``: one-shot commands for the loop
(mapping on/off, lidar mode, goals, set pose) given while it keeps holding its gait command.

``CommandStack`` stacks sources by priority (DESIGN.md: person > navigation > script):

- person sources first (keyboard, station): the first with an opinion wins; a person's Stop
  also cancels the navigator's goal, so a person's Stop always wins;
- then the navigator, while it has a goal (it turns Goal/Explore into walking);
- then the other sources (command files, routes);
- nobody: ``Stop()``.

A loop command held by a source (a command-file line ``t goto X Y``) is an event once, when the
source starts holding it, and leaves that source without a gait opinion until its next line.
Goal, Explore and CancelGoal go to the navigator; the rest come out of ``pop_events()`` for the loop.

A command file is a timeline: its next gait line (``t forward``, ``t stop``, ...) takes over at its
time, so a ``goto`` or ``explore`` the same source gave and the navigator has not finished is
canceled then ("superseded by the next command line"), as a new goal preempts the current one in
Nav2. Loop-command lines (mapping, lidar mode) do not interrupt it; goals given by a person (the
station, ``--goal``) are not canceled by a script.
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

from spider.runtime.command_file import TimedCommand, load_command_file
from spider.errors import ConfigError
from spider.paths import ROUTES_DIR
from spider.runtime.keyboard import TeleopState
from spider.runtime.vocabulary import (
    CancelGoal, Command, Explore, GaitCommand, Goal, LoopCommand, ServoPower, SetMapping, Stop, Walk, is_gait_command,
)


class CommandSource(Protocol):
    """What the command stack reads every tick. ``t``: robot seconds since the run started."""

    name: str  # shown in status and snapshots
    done: bool  # the source asks the run to end

    def command(self, t: float) -> Command | None: ...


class Navigator(Protocol):
    """What the stack needs of navigation (nav/ behind spider/navigation/navigator.py)."""

    active: bool  # has a goal or an exploration in progress

    def handle(self, command: LoopCommand) -> None:
        """Goal, Explore or CancelGoal."""
        ...

    def command(self, t: float) -> GaitCommand | None:
        """The walk command of this tick while active."""
        ...


NAV_COMMANDS = (Goal, Explore, CancelGoal)


class CommandStack:
    """Sources stacked by priority; see the module docstring for the rule."""

    name = "stack"

    def __init__(self, sources: Iterable[CommandSource] = (), persons: Iterable[CommandSource] = (),
                 navigator: Navigator | None = None) -> None:
        self.persons = list(persons)
        self.sources = list(sources)
        self.navigator = navigator
        self._last: dict[int, Command | None] = {}
        self._events: list[LoopCommand] = []
        self._nav_owner: int | None = None  # id() of the source whose Goal/Explore the navigator holds
        self.source_name = "none"  # who gave the command of the last tick
        self.status = ""

    @property
    def done(self) -> bool:
        return any(s.done for s in self.persons + self.sources)

    def add_person(self, source: CommandSource) -> None:
        self.persons.insert(0, source)

    def _poll(self, src: CommandSource, t: float, person: bool) -> GaitCommand | None:
        c = src.command(t)
        changed = self._last.get(id(src), None) != c
        self._last[id(src)] = c
        events = getattr(src, "events", None)
        for e in (events() if events is not None else ()):
            self._event(e, src)
        if c is None:
            return None
        if not is_gait_command(c):
            if changed:
                self._event(c, src)
            return None
        nav_busy = self.navigator is not None and self.navigator.active
        if person and changed and isinstance(c, (Stop, ServoPower)) and nav_busy:
            self._cancel("canceled by a person")  # a person's Stop always wins
        elif not person and changed and nav_busy and self._nav_owner == id(src):
            self._cancel("superseded by the next command line")  # the file's next line takes over at its time
        return c

    def _cancel(self, reason: str) -> None:
        cancel = getattr(self.navigator, "cancel", None)
        if cancel is not None:
            cancel(reason)
        else:
            self.navigator.handle(CancelGoal())
        self._nav_owner = None

    def _event(self, e: LoopCommand, src: CommandSource | None = None) -> None:
        if isinstance(e, NAV_COMMANDS) and self.navigator is not None:
            self._nav_owner = None if isinstance(e, CancelGoal) or src is None else id(src)
            self.navigator.handle(e)
        else:
            self._events.append(e)

    def command(self, t: float) -> GaitCommand:
        person = [self._poll(s, t, True) for s in self.persons]
        other = [self._poll(s, t, False) for s in self.sources]
        for src, c in zip(self.persons, person):
            if c is not None:
                self.source_name, self.status = src.name, getattr(src, "status", "")
                return c
        if self.navigator is not None and self.navigator.active:
            c = self.navigator.command(t)
            if c is not None:
                self.source_name, self.status = "navigator", getattr(self.navigator, "status", "")
                return c
        for src, c in zip(self.sources, other):
            if c is not None:
                self.source_name, self.status = src.name, getattr(src, "status", "")
                return c
        self.source_name = "none"
        return Stop()

    def pop_events(self) -> list[LoopCommand]:
        """Loop commands given since the last call (mapping, lidar mode, set pose, ...), oldest first."""
        out, self._events = self._events, []
        return out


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
    """A person at the keys (teleop_twist_keyboard layout, spider/runtime/keyboard.py): a person source of the stack.

    No opinion (None) until the first key; from then on it holds what the keys set (a walk, or
    Stop after the stop key), so a person who took over keeps it. The power keys give ServoPower
    (held while limp); the mapping keys become SetMapping events (``events()``) for the loop.
    """

    name = "keys"

    def __init__(self, keys: "KeyReader", state: TeleopState | None = None, echo=None) -> None:
        self.keys = keys
        self.state = state or TeleopState()
        self.echo = echo  # callable(str) for what a key did, or None
        self._power = self.state.power
        self._mapping = self.state.mapping
        self._pressed = False
        self._events: list[LoopCommand] = []
        self.status = "keys: i , j l k  q z  p P  r R  Ctrl-C"  # what the last key did

    @property
    def done(self) -> bool:
        return self.state.quit

    def events(self) -> list[LoopCommand]:
        """SetMapping for each mapping key since the last call."""
        out, self._events = self._events, []
        return out

    def command(self, t: float) -> Command | None:
        for key in self.keys.poll(t):
            self._pressed = True
            self.status = self.state.press(key)
            if self.state.mapping != self._mapping:
                self._mapping = self.state.mapping
                self._events.append(SetMapping(self._mapping))
            if self.echo is not None:
                self.echo(self.status)
        if not self._pressed:
            return None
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

    def status_line(self, text: str) -> None:
        """Show what the last key did on one line that rewrites itself (raw mode: "\r", never a bare "\n")."""
        os.write(self.fd if os.isatty(self.fd) else sys.stderr.fileno(), f"\r{text}\x1b[K".encode())
        self._status_shown = True

    def close(self) -> None:
        """Leave the status line and restore the terminal's mode."""
        if getattr(self, "_status_shown", False):
            os.write(self.fd, b"\r\n")
        termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
