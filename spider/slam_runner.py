"""Where the SLAM engine runs: in step with the loop (deterministic sim) or beside it (real time).

The 50 Hz gait loop must never wait on SLAM (DESIGN.md). ``InStepSlam`` processes each scan at
once, so a headless sim run is deterministic for a seed. ``ThreadedSlam`` feeds a worker thread
through a bounded queue; when the queue is full the oldest scan is dropped and counted. The loop
reads the latest pose either way. Both fill the loop's pose-estimator slot (spider/loop.py
``PoseEstimator``): submit(ScanEvent), latest, request_map, latest_map, debug, loop_closures,
dropped, finish.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

import numpy as np

from spider.stream import ScanEvent


def count_loop_closures(engine: Any) -> int:
    """Number of accepted loop closures of a SLAM engine (a list or a count)."""
    lc = getattr(engine, "loop_closures", 0)
    return int(lc) if isinstance(lc, (int, np.integer)) else len(lc)


class InStepSlam:
    """Runs ``engine.add_scan`` inside the loop's tick: deterministic, may stall the tick."""

    threaded = False

    def __init__(self, engine: Any) -> None:
        self.engine = engine
        self.latest: Any = None  # last ScanResult
        self.latest_map: Any = None  # last GridMap asked for with request_map
        self.results: list[Any] = []
        self.dropped = 0
        self.busy_s = 0.0  # wall time spent in the engine [s]

    def submit(self, event: ScanEvent) -> None:
        """The scan with its odometry prior (world frame) and covariance."""
        t0 = time.perf_counter()
        self.latest = self.engine.add_scan(event.scan, odom_pose=event.odom, odom_cov=event.odom_cov)
        self.results.append(self.latest)
        self.busy_s += time.perf_counter() - t0

    def request_map(self, resolution_m: float) -> None:
        t0 = time.perf_counter()
        self.latest_map = self.engine.occupancy_map(resolution_m)
        self.busy_s += time.perf_counter() - t0

    @property
    def loop_closures(self) -> int:
        return count_loop_closures(self.engine)

    def debug(self) -> dict:
        return self.engine.debug()

    def finish(self) -> None:
        t0 = time.perf_counter()
        self.engine.finish()
        self.busy_s += time.perf_counter() - t0

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """After finish: stamps (N,) [s] and poses (N, 3) of every mapped scan."""
        return self.engine.trajectory()

    def final_map(self, resolution_m: float) -> Any:
        """After finish: the occupancy map (slam.GridMap) at ``resolution_m`` [m/cell]."""
        return self.engine.occupancy_map(resolution_m)


class ThreadedSlam(InStepSlam):
    """Runs the engine in a worker thread fed by a bounded queue (drop oldest when full)."""

    threaded = True

    def __init__(self, engine: Any, queue_size: int = 4) -> None:
        super().__init__(engine)
        self._queue: deque = deque()
        self._queue_size = int(queue_size)
        self._cv = threading.Condition()
        self._map_resolution: float | None = None
        self._debug: dict = {}
        self._debug_wanted = False  # set by the first debug() call: headless runs never pay for it
        self._stop = False
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="slam", daemon=True)
        self._thread.start()

    def submit(self, event: ScanEvent) -> None:
        """Queue the scan for the worker (never blocks; a full queue drops its oldest scan)."""
        self._raise_worker_error()
        with self._cv:
            if len(self._queue) >= self._queue_size:
                self._queue.popleft()
                self.dropped += 1
            self._queue.append((event.scan, np.array(event.odom, float), np.array(event.odom_cov, float)))
            self._cv.notify()

    def request_map(self, resolution_m: float) -> None:
        with self._cv:
            self._map_resolution = float(resolution_m)
            self._cv.notify()

    def debug(self) -> dict:
        """The engine's debug data as of the last scan the worker processed after the first call."""
        self._debug_wanted = True
        return self._debug

    def _work(self) -> None:
        try:
            while True:
                with self._cv:
                    while not self._queue and self._map_resolution is None and not self._stop:
                        self._cv.wait()
                    if self._stop and not self._queue:
                        return
                    item = self._queue.popleft() if self._queue else None
                    res, self._map_resolution = self._map_resolution, None
                t0 = time.perf_counter()
                if item is not None:
                    scan, pose, cov = item
                    result = self.engine.add_scan(scan, odom_pose=pose, odom_cov=cov)
                    self.results.append(result)
                    self.latest = result
                    if self._debug_wanted:
                        self._debug = self.engine.debug()
                if res is not None:
                    self.latest_map = self.engine.occupancy_map(res)
                self.busy_s += time.perf_counter() - t0
        except BaseException as exc:  # surfaced in the loop's thread by submit/finish
            self._error = exc

    def _raise_worker_error(self) -> None:
        if self._error is not None:
            raise RuntimeError(f"SLAM worker failed: {self._error!r}") from self._error

    def finish(self) -> None:
        """Process what is queued, stop the worker, then finish the engine."""
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join()
        self._raise_worker_error()
        super().finish()


def make_slam_runner(engine: Any, threaded: bool, queue_size: int = 4) -> InStepSlam:
    """In step for deterministic headless sim runs, threaded when paced by the wall clock."""
    return ThreadedSlam(engine, queue_size) if threaded else InStepSlam(engine)
