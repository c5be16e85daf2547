"""How a process of ours ends: stop signals as Ctrl-C, the outputs still written, the servos powered down.

``stop_signals()`` (around every `spider` command, spider/cli/main.py) turns SIGINT, SIGTERM and
SIGHUP (Ctrl-C, ``kill`` or a service manager's stop, a closed SSH session) into one exception,
``Interrupted`` (a ``KeyboardInterrupt`` carrying the signal's name), raised in the main thread. Every
``except KeyboardInterrupt`` that ends a run early (the control loop's, a command's own) therefore
handles all three alike, and the command exits with 128 + the signal's number, as a shell reports a
process killed by it. ``deferred()`` marks work a signal must not cut in the middle: the control
loop (it ends after the tick in progress, spider/session/session.py), an offline feed (`spider slam`
and `localize` stop between two scans), the final optimisation and the outputs, the power-down. A
signal arriving there is recorded (``stop_signal()``) and the work notices it or goes on to its
end; a second one raises after all (a person pressing Ctrl-C again means it), never in a power-down.

``powered_down_on_exit(robot)`` closes the robot (servos off) however its body ends; ``atexit``
covers an interpreter exit that bypasses it. Used outside ``stop_signals`` (a library user, a test),
it handles SIGTERM and SIGHUP itself, as SystemExit(128 + signal) so the process ends with the code
a shell expects.
"""

from __future__ import annotations

import atexit
import signal
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Iterator

from spider.robot.hal import Robot

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(KeyboardInterrupt):
    """A stop signal (SIGINT, SIGTERM, SIGHUP) in the main thread; ``name`` says which, ``exit_code`` is 128 + its number."""

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        self.name = signal.Signals(signum).name
        super().__init__(self.name)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


@dataclass
class _Guard:
    """The state of the active ``stop_signals`` block (one per process, the main thread's)."""

    received: list[int] = field(default_factory=list)  # signal numbers in the order they came
    deferring: list[bool] = field(default_factory=list)  # one entry per open ``deferred`` block: may a second signal raise?
    handled: tuple[int, ...] = ()  # the signals whose handler is ``handle``

    def handle(self, signum: int, _frame: object) -> None:
        self.received.append(signum)
        if self.deferring and (len(self.received) == 1 or not all(self.deferring)):
            return  # recorded; the deferred work finishes and the command then exits 128 + n
        raise Interrupted(signum)


_guard: _Guard | None = None


def stop_signal() -> str | None:
    """The name of the first stop signal received inside the active ``stop_signals`` block ('SIGTERM', ...), else None."""
    return signal.Signals(_guard.received[0]).name if _guard is not None and _guard.received else None


def stop_exit_code() -> int | None:
    """128 + the number of the first stop signal received, else None."""
    return 128 + _guard.received[0] if _guard is not None and _guard.received else None


def signals_received() -> int:
    """How many stop signals the active ``stop_signals`` block has received."""
    return len(_guard.received) if _guard is not None else 0


def reinstall_stop_handlers() -> None:
    """Put the handlers back after a library replaced them (``ray.init`` installs its own SIGTERM handler)."""
    if _guard is not None and threading.current_thread() is threading.main_thread():
        for sig in _guard.handled:
            signal.signal(sig, _guard.handle)


@contextmanager
def stop_signals() -> Iterator[None]:
    """Inside the block SIGINT, SIGTERM and SIGHUP raise ``Interrupted`` in the main thread (the module docstring
    says why); the previous handlers are back afterwards. Outside the main thread (Python's rule) nothing changes."""
    global _guard
    if threading.current_thread() is not threading.main_thread() or _guard is not None:
        yield
        return
    guard = _Guard()
    # a signal the parent set to ignore stays ignored (`nohup` ignores SIGHUP; Python leaves SIGINT alone the same way)
    previous = {sig: signal.signal(sig, guard.handle) for sig in STOP_SIGNALS if signal.getsignal(sig) is not signal.SIG_IGN}
    guard.handled = tuple(previous)
    _guard = guard
    try:
        yield
    finally:
        _guard = None
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextmanager
def deferred(insistent_raises: bool = True) -> Iterator[None]:
    """A stop signal inside the block is recorded, not raised (the block is the run's end: its outputs, the power-down).

    ``insistent_raises``: a second signal raises ``Interrupted`` after all (False: never, for a power-down).
    Only the main thread's blocks count (signals are handled there); elsewhere, and outside ``stop_signals``,
    this does nothing."""
    guard = _guard
    if guard is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    guard.deferring.append(insistent_raises)
    try:
        yield
    finally:
        guard.deferring.pop()


def _terminate(signum: int, _frame: object) -> None:
    raise SystemExit(128 + signum)  # unwinds the main thread through every finally: block


@contextmanager
def powered_down_on_exit(robot: Robot) -> Iterator[Robot]:
    """Run the body with ``robot``; close it (servo power off) however the body ends.

    Inside ``stop_signals`` a signal is ``Interrupted`` and unwinds through here; the power-down itself
    is ``deferred`` (no signal cuts it short). Outside it, SIGTERM and SIGHUP become SystemExit(128 +
    signal) and SIGINT stays KeyboardInterrupt. Handlers are only installed from the main thread
    (Python's rule) and restored afterwards.
    """
    previous: dict[int, object] = {}
    if _guard is None and threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP):
            previous[sig] = signal.signal(sig, _terminate)
    atexit.register(robot.close)
    try:
        yield robot
    finally:
        try:
            with deferred(insistent_raises=False):
                robot.close()
        finally:
            atexit.unregister(robot.close)
            for sig, handler in previous.items():
                signal.signal(sig, handler)
