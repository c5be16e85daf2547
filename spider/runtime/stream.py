"""The loop's one state stream out: a typed snapshot per tick, and the observers that subscribe to it.

Every tick the control loop publishes one ``Snapshot``. Observers attach in one of two ways:

- ``stream.attach(observer)``: ``observer.publish(snap)`` runs inside the tick. Only for cheap,
  deterministic observers of headless sim runs (progress bar, recorder, Rerun in a fast sim run),
  so a seeded run gives the same outputs every time.
- ``stream.subscribe(maxlen)``: a ``Subscription`` with a bounded queue that another thread reads
  (``get``/``drain``). When it is full the oldest snapshot is dropped and counted: a slow observer
  (a browser, the navigator's planner) loses snapshots, never delays a tick. ``maxlen=1`` is
  latest-wins.

Data that is "new this tick" (``scans``) is only in the snapshot of that tick; the latest of each
kind (``latest_scan``, ``slam_pose``, ``map``, ``debug``) rides along in every snapshot with a
sequence number, so a latest-wins observer that missed snapshots still sees the newest of each.
Snapshots are immutable by convention: the loop never mutates an array it has published.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from spider.runtime.vocabulary import Command
from spider.robot.hal import LidarScan


class GridLike(Protocol):
    """An occupancy grid as observers read it (slam.GridMap is one; the runtime never imports slam)."""

    data: np.ndarray  # (H, W) int8: -1 unknown, 0 free .. 100 occupied; row 0 = lowest y
    resolution: float  # [m / cell]
    origin: tuple[float, float, float]  # pose of the lower-left corner of cell (0, 0): x [m], y [m], yaw [rad]


@dataclass(frozen=True)
class ScanEvent:
    """One lidar revolution as the loop saw it, with the poses at its stamp."""

    scan: LidarScan
    odom: np.ndarray  # (3,) gait odometry at scan.stamp, world frame [m, m, rad]
    odom_cov: np.ndarray  # (3, 3) covariance of the odometry motion since the previous scan (the increment), world frame
    truth: np.ndarray | None = None  # (3,) sim ground truth at scan.stamp (evaluation only)


@dataclass(frozen=True)
class Truth:
    """Sim-only ground truth of this tick (evaluation and display only; never fed back to the stack)."""

    pose: np.ndarray  # (3,) [m, m, rad] world frame
    position: np.ndarray  # (3,) body origin [m]
    quat_wxyz: np.ndarray  # (4,)
    fallen: bool = False
    collisions: int = 0  # contacts of body/legs with world geometry so far (sim)


@dataclass(frozen=True)
class Snapshot:
    """The loop's state at the end of one tick. Units: SI; poses (x, y, yaw) in the world frame."""

    t: float  # robot time [s]
    tick: int
    command: Command  # the gait command in force this tick
    source: str  # name of the command source that gave it
    q: np.ndarray  # (8, 3) joint targets sent to the robot [rad]
    phases: np.ndarray  # (8,) gait phases [0, 1)
    powered: bool  # servo power as last switched by the loop
    pose: np.ndarray  # (3,) best pose estimate now: latest SLAM/localisation pose + odometry since
    odom: np.ndarray  # (3,) gait odometry, world frame
    scans: tuple[ScanEvent, ...] = ()  # revolutions that arrived this tick
    latest_scan: ScanEvent | None = None
    scan_seq: int = 0  # number of scans so far
    slam_pose: np.ndarray | None = None  # (3,) latest SLAM (or localisation) pose of a scan
    slam_stamp: float | None = None  # robot time of that scan [s]
    slam_seq: int = 0
    map: GridLike | None = None  # latest map of the estimator (a slam.GridMap; refreshed at a lower rate)
    map_seq: int = 0
    debug: dict | None = None  # latest matcher debug grids: correlation_grid, score_grid (lower rate)
    debug_seq: int = 0
    mapping: bool = True
    nav: dict | None = None  # navigator status (goal, plan, state: Navigator.status_dict) when a navigator runs
    localization: Any = None  # what the estimator shows beside its pose (ReportsView.extra: a localiser's particles)
    status: dict = field(default_factory=dict)  # counters: overruns, dropped_scans, loop_closures, falls, link ...
    truth: Truth | None = None  # sim only, explicit
    twin: dict | None = None  # shadow twin status (residual, alarm, diagnosis: spider/twin/shadow.py) when one runs


class Observer(Protocol):
    """Something that watches the loop. ``publish`` runs in the tick: it must be quick."""

    def publish(self, snap: Snapshot) -> None: ...

    def close(self) -> None: ...


class Subscription:
    """A bounded queue of snapshots for a reader in another thread; full -> drop the oldest, count it."""

    def __init__(self, maxlen: int = 1) -> None:
        if maxlen < 1:
            raise ValueError(f"maxlen must be >= 1, got {maxlen}")
        self._q: deque[Snapshot] = deque()
        self._maxlen = int(maxlen)
        self._cv = threading.Condition()
        self.dropped = 0
        self.delivered = 0
        self.closed = False

    def put(self, snap: Snapshot) -> None:
        """Called by the loop: never blocks."""
        with self._cv:
            if len(self._q) >= self._maxlen:
                self._q.popleft()
                self.dropped += 1
            self._q.append(snap)
            self._cv.notify()

    def get(self, timeout: float | None = None) -> Snapshot | None:
        """The oldest queued snapshot; waits up to ``timeout`` [s]; None on timeout or once closed."""
        with self._cv:
            if not self._q and not self.closed:
                self._cv.wait(timeout)
            if not self._q:
                return None
            self.delivered += 1
            return self._q.popleft()

    def drain(self) -> list[Snapshot]:
        """Everything queued, oldest first, without waiting."""
        with self._cv:
            out = list(self._q)
            self._q.clear()
            self.delivered += len(out)
            return out

    def close(self) -> None:
        with self._cv:
            self.closed = True
            self._cv.notify_all()


class StateStream:
    """Fan-out of the loop's snapshots to inline observers and to queued subscriptions."""

    def __init__(self) -> None:
        self._observers: list[Observer] = []
        self._subs: list[Subscription] = []
        self._lock = threading.Lock()
        self.latest: Snapshot | None = None
        self.published = 0
        self.busy_s: dict[str, float] = {}  # wall time spent in each inline observer [s], by its name

    @staticmethod
    def _name(observer: Observer) -> str:
        return getattr(observer, "name", type(observer).__name__)

    def attach(self, observer: Observer) -> Observer:
        """Run ``observer.publish`` inside every tick (cheap observers only); returns it."""
        self._observers.append(observer)
        self.busy_s.setdefault(self._name(observer), 0.0)
        return observer

    def subscribe(self, maxlen: int = 1) -> Subscription:
        """A queue for a reader in another thread (maxlen 1 = latest wins)."""
        sub = Subscription(maxlen)
        with self._lock:
            self._subs.append(sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        with self._lock:
            if sub in self._subs:
                self._subs.remove(sub)
        sub.close()

    def publish(self, snap: Snapshot) -> None:
        """Called once per tick by the loop."""
        self.latest = snap
        self.published += 1
        for obs in self._observers:
            t0 = time.perf_counter()
            obs.publish(snap)
            name = self._name(obs)
            self.busy_s[name] += time.perf_counter() - t0
        with self._lock:
            subs = list(self._subs)
        for sub in subs:
            sub.put(snap)

    def close(self) -> None:
        """Close every observer and subscription (end of the run)."""
        for obs in self._observers:
            obs.close()
        with self._lock:
            subs, self._subs = self._subs, []
        for sub in subs:
            sub.close()
