"""Localisation on a saved map in the loop's estimator slot: in step (deterministic sim) or beside the loop.

The same small interface as spider/estimators/slam_runner.py's runners (submit(ScanEvent), latest with
.stamp/.pose, request_map/latest_map, debug, loop_closures, dropped, finish), plus ``handle`` for
SetPose / GlobalLocalize and ``extra()`` (the particle cloud, estimate and covariance, published as
``Snapshot.localization``). ``latest_map`` is the map being localised on. When paced by the wall
clock the filter runs in a worker thread fed through a bounded queue (spider/estimators/worker.py,
shared with the SLAM runner; full: the oldest scan is dropped and counted); commands go through
the same queue, so they apply in order with the scans.

A map that does not match the place (another building, the wrong resolution: localization/map_match.py)
is said once, when the filter's map check decides it: one line through ``warn`` (the CLI's: a
``spider: warning: ...`` line on stderr), and ``map_mismatch`` / ``map_mismatch_reason`` for the
run's metrics (spider/session/metrics.py's localization_metrics). The filter carries on; the commands that
localise end with exit code 4 (spider/cli/main.py).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable

import numpy as np

from spider.runtime.vocabulary import GlobalLocalize, SetPose
from localization import Amcl, AmclConfig, Estimate
import se2
from slam.map_io import GridMap
from slam.preprocess import scan_to_points
from spider.estimators.worker import EstimatorWorker
from spider.runtime.stream import ScanEvent


@dataclass(frozen=True)
class LocalizationView:
    """What observers see of the filter (Snapshot.localization): copies, never the filter's own arrays."""

    stamp: float
    particles: np.ndarray  # (N, 3) [m, m, rad]
    weights: np.ndarray  # (N,)
    pose: np.ndarray  # (3,) estimate
    cov: np.ndarray  # (3, 3) heaviest cluster's covariance
    n_clusters: int
    fit: float  # scan fit 0..1
    injection_probability: float


@dataclass(frozen=True)
class _Command:
    """A SetPose / GlobalLocalize queued for the worker, with the odometry it refers to."""

    cmd: Any
    odom: np.ndarray | None


class InStepLocalization:
    """Runs the localiser inside the loop's tick: deterministic for a seed."""

    threaded = False
    loop_closures = 0  # a localiser closes no loops
    dropped = 0  # in step nothing is dropped

    def __init__(self, grid: GridMap, config: AmclConfig | None = None, initial_pose: np.ndarray | None = None,
                 initial_cov: np.ndarray | None = None, seed: int = 0, warn: Callable[[str], None] | None = None) -> None:
        """``initial_pose`` None: global localisation from a uniform spread over the free space.
        ``warn``: called once with a line of text when the map turns out not to match (None: silent)."""
        self.amcl = Amcl(grid, config, seed)
        self.warn = warn
        self._warned = False
        if initial_pose is None:
            self.amcl.global_localization()
        else:
            self.amcl.set_pose(np.asarray(initial_pose, dtype=float), initial_cov)
        self.latest: Estimate | None = None
        self.latest_map: GridMap | None = None
        self.results: list[Estimate] = []
        self.busy_s = 0.0  # wall time spent in the filter [s]
        self._prev_odom: tuple[float, np.ndarray] | None = None
        self._submitted_odom: np.ndarray | None = None  # odometry of the last scan the loop submitted
        self._view: LocalizationView | None = None

    # ---- the estimator slot -----------------------------------------------------------------
    def submit(self, event: Any) -> None:
        """One ScanEvent (scan, odom (3,) world frame, odom_cov, truth)."""
        self._submitted_odom = np.asarray(event.odom, dtype=float)
        self._process(event)

    def request_map(self, resolution_m: float | None = None) -> None:
        """The map does not change: latest_map is the loaded map (at its own resolution)."""
        self.latest_map = self.amcl.grid

    def debug(self) -> dict:
        return {}

    def handle(self, cmd: Any) -> bool:
        """SetPose -> restart around that pose; GlobalLocalize -> uniform spread. True if handled."""
        if isinstance(cmd, (SetPose, GlobalLocalize)):
            self._apply(cmd, self._submitted_odom)
            return True
        return False

    def extra(self) -> LocalizationView | None:
        return self._view

    def finish(self) -> None:
        pass

    @property
    def map_mismatch(self) -> bool:
        """The scans never fitted the map in the check's first seconds (localization/map_match.py)."""
        return self.amcl.map_check.mismatch

    @property
    def map_mismatch_reason(self) -> str | None:
        return self.amcl.map_check.reason

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps (N,), poses (N, 3)) of every scan processed."""
        if not self.results:
            return np.zeros(0), np.zeros((0, 3))
        return np.array([r.stamp for r in self.results]), np.array([r.pose for r in self.results])

    # ---- work -------------------------------------------------------------------------------
    def _apply(self, cmd: Any, odom: np.ndarray | None) -> None:
        """The pose (or the spread) holds at ``odom``, the odometry of the last scan submitted before the command."""
        if isinstance(cmd, SetPose):
            self.amcl.set_pose(np.array([cmd.x, cmd.y, cmd.yaw], dtype=float), odom=odom)
        else:
            self.amcl.global_localization(odom=odom)

    def _process(self, event: Any) -> None:
        t0 = time.perf_counter()
        self._update(event)
        self.busy_s += time.perf_counter() - t0

    def _update(self, event: Any) -> None:
        scan, odom = event.scan, np.asarray(event.odom, dtype=float)
        cfg = self.amcl.config
        velocity = None  # de-skew with the odometry twist (as the SLAM engine does)
        if self._prev_odom is not None and scan.stamp - self._prev_odom[0] > 1e-3:
            velocity = se2.relative(self._prev_odom[1], odom) / (scan.stamp - self._prev_odom[0])
        self._prev_odom = (float(scan.stamp), odom)
        pts = scan_to_points(scan.angles, scan.ranges, getattr(scan, "offsets", None), max(cfg.laser_min_range, 0.0),
                             cfg.laser_max_range, velocity)
        est = self.amcl.add_scan(float(scan.stamp), pts, odom)
        self.results.append(est)
        self.latest = est
        if self.amcl.map_check.mismatch and not self._warned:
            self._warned = True
            if self.warn is not None:
                self.warn(f"the map does not match: {self.amcl.map_check.reason}")
        if est.updated:
            pf = self.amcl.pf
            self._view = LocalizationView(est.stamp, pf.particles.copy(), pf.weights.copy(), est.pose.copy(),
                                          est.cov.copy(), est.n_clusters, est.fit, pf.injection_probability)


class ThreadedLocalization(InStepLocalization):
    """The localiser in a worker thread, fed by a bounded queue (spider/estimators/worker.py: the oldest scan
    is dropped when full; SetPose / GlobalLocalize are never dropped and apply in order with the scans)."""

    threaded = True

    def __init__(self, grid: GridMap, config: AmclConfig | None = None, initial_pose: np.ndarray | None = None,
                 initial_cov: np.ndarray | None = None, seed: int = 0, queue_size: int = 4,
                 warn: Callable[[str], None] | None = None) -> None:
        super().__init__(grid, config, initial_pose, initial_cov, seed, warn)
        self.worker = EstimatorWorker("localization", self._work_item, queue_size=queue_size, label="localisation")

    @property
    def dropped(self) -> int:  # type: ignore[override]
        return self.worker.dropped

    def submit(self, event: Any) -> None:
        self.worker.submit(event)
        self._submitted_odom = np.asarray(event.odom, dtype=float)

    def handle(self, cmd: Any) -> bool:
        if isinstance(cmd, (SetPose, GlobalLocalize)):
            self.worker.submit(_Command(cmd, self._submitted_odom), droppable=False)
            return True
        return False

    def _work_item(self, item: Any) -> None:
        if isinstance(item, _Command):
            t0 = time.perf_counter()
            self._apply(item.cmd, item.odom)
            self.busy_s += time.perf_counter() - t0
        else:
            self._process(item)

    def finish(self) -> None:
        """Process what is queued, then stop the worker."""
        self.worker.finish()


def make_localization_runner(grid: GridMap, threaded: bool, config: AmclConfig | None = None,
                             initial_pose: np.ndarray | None = None, seed: int = 0,
                             queue_size: int = 4, warn: Callable[[str], None] | None = None) -> InStepLocalization:
    """In step for deterministic headless sim runs, threaded when paced by the wall clock."""
    if threaded:
        return ThreadedLocalization(grid, config, initial_pose, seed=seed, queue_size=queue_size, warn=warn)
    return InStepLocalization(grid, config, initial_pose, seed=seed, warn=warn)


def stderr_warning(prog: str, map_path: Any) -> Callable[[str], None]:
    """``warn`` for the CLI: one ``PROG: warning: MAP: ...`` line on stderr."""
    def warn(text: str) -> None:
        print(f"{prog}: warning: {map_path}: {text}", file=sys.stderr, flush=True)

    return warn


def localizer_from_options(map_yaml: Any, initial_pose: np.ndarray | None, global_localization: bool, threaded: bool,
                           seed: int = 0, config: AmclConfig | None = None) -> InStepLocalization:
    """The estimator `spider run --map MAP [--initial-pose X,Y,YAW | --global]` puts in the loop's slot.

    ``initial_pose``: where the robot starts (the spawn in the sim, the origin on the robot, or
    --initial-pose); ignored with ``global_localization``. Bad maps and poses off the map raise
    ConfigError naming the file, before anything runs.
    """
    from localization import load_map
    from slam.map_io import MapFormatError
    from spider.errors import ConfigError

    try:
        grid = load_map(map_yaml)
    except MapFormatError as exc:
        raise ConfigError(str(exc)) from exc
    start = None if global_localization else np.asarray(initial_pose if initial_pose is not None else np.zeros(3), dtype=float)
    try:
        return make_localization_runner(grid, threaded, config, start, seed, warn=stderr_warning("spider", map_yaml))
    except ValueError as exc:
        raise ConfigError(f"{map_yaml}: {exc}") from exc


def localize_scans(scans: list, grid: Any, config: Any, initial_pose: Any, seed: int = 0,
                   progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None, warn: Any = None,
                   stop: Callable[[], bool] | None = None) -> tuple[InStepLocalization, dict]:
    """Replay logged scans (with ``.odom_pose``) through the in-step runner -> (runner, timing: scans, wall_s, cpu_s, realtime_factor).

    What `spider localize` and the localisation benchmark run on a log. ``progress`` wraps the scans
    for a progress bar; ``warn``: see InStepLocalization; ``stop()``: asked before each scan, True
    ends the feed there (a stop signal). Raises ValueError for a bad map or config.
    """
    runner = InStepLocalization(grid, config, initial_pose=initial_pose, seed=seed, warn=warn)
    cov = np.eye(3) * 1e-4
    t0, cpu0 = time.perf_counter(), time.thread_time()
    for scan in (progress(scans) if progress is not None else scans):
        if stop is not None and stop():
            break
        runner.submit(ScanEvent(scan, np.asarray(scan.odom_pose, dtype=float), cov))
    wall, cpu = time.perf_counter() - t0, time.thread_time() - cpu0
    stamps, _ = runner.trajectory()
    data_s = float(stamps.max() - stamps.min()) if len(stamps) > 1 else 0.0
    return runner, {"scans": len(runner.results), "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
                    "realtime_factor": data_s / max(wall, 1e-9)}
