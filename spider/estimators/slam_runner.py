"""Where the SLAM engine runs: in step with the loop (deterministic sim) or beside it (real time).

The 50 Hz gait loop must never wait on SLAM (DESIGN.md). ``InStepSlam`` processes each scan at
once, so a headless sim run is deterministic for a seed. ``ThreadedSlam`` feeds a worker thread
through a bounded queue (spider/estimators/worker.py, shared with the localisation runner); when
the queue is full the oldest scan is dropped and counted. The loop
reads the latest pose either way. Both fill the loop's pose-estimator slot (spider/runtime/loop.py
``PoseEstimator``): submit(ScanEvent), latest, request_map, latest_map, debug, loop_closures,
dropped, finish.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from spider.estimators.worker import EstimatorWorker
from spider.runtime.stream import ScanEvent


def count_loop_closures(engine: Any) -> int:
    """Number of accepted loop closures of a SLAM engine (a list or a count)."""
    lc = getattr(engine, "loop_closures", 0)
    return int(lc) if isinstance(lc, (int, np.integer)) else len(lc)


class InStepSlam:
    """Runs ``engine.add_scan`` inside the loop's tick: deterministic, may stall the tick."""

    threaded = False
    dropped = 0  # in step nothing is dropped

    def __init__(self, engine: Any) -> None:
        self.engine = engine
        self.latest: Any = None  # last ScanResult
        self.latest_map: Any = None  # last GridMap asked for with request_map
        self.results: list[Any] = []
        self.busy_s = 0.0  # wall time spent in the engine [s]

    def submit(self, event: ScanEvent) -> None:
        """The scan with its odometry prior (world frame) and covariance."""
        self._add(event.scan, event.odom, event.odom_cov)

    def request_map(self, resolution_m: float) -> None:
        self._make_map(resolution_m)

    def _add(self, scan: Any, odom: np.ndarray, odom_cov: np.ndarray) -> None:
        t0 = time.perf_counter()
        self.latest = self.engine.add_scan(scan, odom_pose=odom, odom_cov=odom_cov)
        self.results.append(self.latest)
        self.busy_s += time.perf_counter() - t0

    def _make_map(self, resolution_m: float) -> None:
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
    """Runs the engine in a worker thread fed by a bounded queue (spider/estimators/worker.py: drop oldest when full)."""

    threaded = True

    def __init__(self, engine: Any, queue_size: int = 4) -> None:
        super().__init__(engine)
        self._debug: dict = {}
        self._debug_wanted = False  # set by the first debug() call: headless runs never pay for it
        self.worker = EstimatorWorker("slam", self._process, self._serve, queue_size, label="SLAM")

    @property
    def dropped(self) -> int:  # type: ignore[override]
        return self.worker.dropped

    def submit(self, event: ScanEvent) -> None:
        """Queue the scan for the worker (never blocks; a full queue drops its oldest scan)."""
        self.worker.submit((event.scan, np.array(event.odom, float), np.array(event.odom_cov, float)))

    def request_map(self, resolution_m: float) -> None:
        self.worker.request("map", float(resolution_m))

    def debug(self) -> dict:
        """The engine's debug data as of the last scan the worker processed after the first call."""
        self._debug_wanted = True
        return self._debug

    def _process(self, item: tuple) -> None:
        self._add(*item)
        if self._debug_wanted:
            self._debug = self.engine.debug()

    def _serve(self, requests: dict) -> None:
        self._make_map(requests["map"])

    def finish(self) -> None:
        """Process what is queued, stop the worker, then finish the engine."""
        self.worker.finish()
        super().finish()


def make_slam_runner(engine: Any, threaded: bool, queue_size: int = 4) -> InStepSlam:
    """In step for deterministic headless sim runs, threaded when paced by the wall clock."""
    return ThreadedSlam(engine, queue_size) if threaded else InStepSlam(engine)
