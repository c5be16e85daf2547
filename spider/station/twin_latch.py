"""The last shadow-twin alarm, kept for the panel after the twin clears it, until a newer one.

The twin's status (``Snapshot.twin["alarm"]``) is the alarm *in force*: it goes after 3 s quiet
(spider/twin/alarm.py ``clear_s``), which a person who looked away for those seconds would never
see. Alarm panels (ISA-18.2's alarm states) keep an alarm that returned to normal listed until it
is acknowledged; so does the station: ``TwinLatch`` (an inline observer of the state stream, a few
comparisons a tick) keeps the last alarm raised and whether it is still in force, and the page
shows it until it is acknowledged *and* cleared. An alarm is named by its time and kind.
"""

from __future__ import annotations

import threading
from typing import Any


def same_alarm(a: dict | None, b: dict | None) -> bool:
    """Two alarm records name the same alarm (time and kind)."""
    return a is not None and b is not None and a.get("kind") == b.get("kind") and abs(float(a["t_s"]) - float(b["t_s"])) < 1e-6


class TwinLatch:
    """Inline observer: the last alarm the twin raised (``alarm``) and whether it is in force (``active``)."""

    name = "station_twin"

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.alarm: dict | None = None
        self.active = False
        self.raised = 0  # alarms seen by this latch

    def publish(self, snap: Any) -> None:
        tw = snap.twin
        if tw is None:
            return
        now = tw.get("alarm")
        with self._lock:
            if now is not None and not same_alarm(now, self.alarm):
                self.alarm = {k: now[k] for k in ("t_s", "kind", "detail")}
                self.raised += 1
            self.active = now is not None and same_alarm(now, self.alarm)

    def close(self) -> None:
        pass

    def view(self) -> dict | None:
        """{"alarm", "active"} for the page, or None before the first alarm."""
        with self._lock:
            return None if self.alarm is None else {"alarm": dict(self.alarm), "active": self.active}
