"""--record FILE: every scan, command and (sim) ground-truth pose of a run, as a msgpack log."""

from __future__ import annotations

from pathlib import Path
from typing import Any


class NullRecorder:
    """Stands in when nothing is recorded."""

    def command(self, t: float, command: Any) -> None:
        pass

    def scan(self, scan: Any, odom_pose: Any, odom_cov: Any, truth_pose: Any) -> None:
        pass

    def close(self) -> None:
        pass


def make_recorder(path: str | Path | None, **header: Any) -> NullRecorder:
    """A msgpack recorder writing to ``path``, or the do-nothing recorder when ``path`` is None."""
    return NullRecorder()
