"""Power off on every way out: normal exit, SIGINT, SIGTERM, unhandled errors (spider serve, calibrate)."""

from __future__ import annotations

import atexit
import signal
import threading
from contextlib import contextmanager
from typing import Iterator

from spider.hal import Robot


def _terminate(signum: int, _frame: object) -> None:
    raise SystemExit(128 + signum)  # unwinds the main thread through every finally: block


@contextmanager
def powered_down_on_exit(robot: Robot) -> Iterator[Robot]:
    """Run the body with ``robot``; close it (servo power off) however the body ends.

    SIGTERM becomes SystemExit and SIGINT stays KeyboardInterrupt, so both unwind through here;
    ``atexit`` covers an interpreter exit that bypasses the body. Handlers are only installed from
    the main thread (Python's rule) and restored afterwards.
    """
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    atexit.register(robot.close)
    try:
        yield robot
    finally:
        try:
            robot.close()
        finally:
            atexit.unregister(robot.close)
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
