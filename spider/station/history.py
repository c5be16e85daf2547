"""What the station remembers of the run for the pages: the trail since the start, loop closures, lidar mode outcomes.

A page that opens (or reloads) after ten minutes must still show where the robot went, as RViz's
path display shows a nav_msgs/Path kept by the publisher, not by the viewer. ``RunHistory`` is an
inline observer of the loop's state stream (``publish`` runs inside each tick: a few float
comparisons), so nothing is missed between the browser's 30 Hz frames.

- The trail is split into segments where the pose jumps (a set pose, a relocalisation, a large
  SLAM correction): a jump is a teleport, not a path, so it is never drawn as one.
- Loop closures are kept as the robot's pose when SLAM's closure count went up.
- Lidar mode requests: the loop keeps the last mode it set and the text of the last refusal
  (``status["lidar_mode"]`` / ``status["refused"]``); a new object in either is a new outcome, so the
  history counts refusals and knows whether the latest request was accepted or refused.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np

TRAIL_STEP_M = 0.02  # a trail point every 2 cm of travel
JUMP_M = 0.25  # a pose change this large in one tick is a jump (the robot walks <= 0.3 m/s: 6 mm a tick)
MAX_POINTS = 20000  # beyond it every other point is dropped (the trail keeps its shape, at half the density)


class RunHistory:
    """Inline observer: the trail (segments of (x, y)), loop closure places, lidar mode outcomes."""

    name = "station_history"

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.segments: list[list[list[float]]] = []
        self.closures: list[list[float]] = []
        self.jumps = 0
        self.lidar = {"requests": 0, "refusals": 0, "last": None, "refused": None}
        self._prev: np.ndarray | None = None
        self._count = 0
        self._loop_closures = 0
        self._mode: Any = None
        self._refusal: Any = None

    def publish(self, snap: Any) -> None:
        pose = np.asarray(snap.pose, dtype=float)
        status = snap.status or {}
        with self._lock:
            self._trail(pose)
            lc = status.get("loop_closures") or 0
            if isinstance(lc, int) and lc > self._loop_closures:
                self.closures.append([round(float(pose[0]), 3), round(float(pose[1]), 3)])
            if isinstance(lc, int):
                self._loop_closures = lc
            mode, refusal = status.get("lidar_mode"), status.get("refused")
            if refusal is not None and refusal is not self._refusal:
                self.lidar.update(requests=self.lidar["requests"] + 1, refusals=self.lidar["refusals"] + 1, last="refused",
                                  refused=str(refusal))
            elif mode is not None and mode is not self._mode:
                self.lidar.update(requests=self.lidar["requests"] + 1, last="accepted", refused=None)
            self._mode, self._refusal = mode, refusal

    def _trail(self, pose: np.ndarray) -> None:
        if not np.all(np.isfinite(pose[:2])):
            return
        xy = [round(float(pose[0]), 3), round(float(pose[1]), 3)]
        prev, self._prev = self._prev, pose
        if prev is None or not self.segments:
            self.segments.append([xy])
            self._count += 1
            return
        if math.hypot(pose[0] - prev[0], pose[1] - prev[1]) > JUMP_M:
            self.jumps += 1
            self.segments.append([xy])
            self._count += 1
            return
        last = self.segments[-1][-1]
        if math.hypot(xy[0] - last[0], xy[1] - last[1]) >= TRAIL_STEP_M - 1e-9:
            self.segments[-1].append(xy)
            self._count += 1
            if self._count > MAX_POINTS:
                self.segments = [s[::2] if len(s) > 2 else s for s in self.segments]
                self._count = sum(len(s) for s in self.segments)

    def view(self) -> dict:
        """A JSON-ready copy for a page that opens now: trail segments, closures, jumps."""
        with self._lock:
            return {"trail": [list(s) for s in self.segments], "closures": list(self.closures), "jumps": self.jumps,
                    "jump_m": JUMP_M, "step_m": TRAIL_STEP_M}

    def lidar_view(self) -> dict:
        with self._lock:
            return dict(self.lidar)

    def close(self) -> None:
        pass
