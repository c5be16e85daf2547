"""Power off on every way out: normal exit, SIGINT, SIGTERM, SIGHUP, unhandled errors (spider serve, run, teleop, calibrate)."""

from __future__ import annotations

import atexit
import signal
import threading
from contextlib import contextmanager
from typing import Iterator

from spider.robot.hal import Robot


def _terminate(signum: int, _frame: object) -> None:
    raise SystemExit(128 + signum)  # unwinds the main thread through every finally: block


@contextmanager
def powered_down_on_exit(robot: Robot) -> Iterator[Robot]:
    """Run the body with ``robot``; close it (servo power off) however the body ends.

    SIGTERM and SIGHUP (``kill``, a closed SSH session) become SystemExit(128 + signal) and SIGINT
    stays KeyboardInterrupt, so all of them unwind through here; ``atexit`` covers an interpreter
    exit that bypasses the body. Handlers are only installed from the main thread (Python's rule)
    and restored afterwards.
    """
    previous: dict[int, object] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP):
            previous[sig] = signal.signal(sig, _terminate)
    atexit.register(robot.close)
    try:
        yield robot
    finally:
        try:
            robot.close()
        finally:
            atexit.unregister(robot.close)
            for sig, handler in previous.items():
                signal.signal(sig, handler)
