"""The control loop of DESIGN.md: command stack -> gait -> robot, every scan -> pose estimator, one snapshot out.

One loop for every backend. 50 Hz ticks on the robot's clock; in the sim ``sleep_until`` steps
physics, so a headless run goes as fast as it can (``pace="sim"``), or is held to the wall clock
(``pace="realtime"``); on the real robot and over the link the robot's clock is the wall clock
(``pace="wall"``). Paced runs count tick overruns and keep each tick's work time.

A tick *overruns* when the loop reaches its wait for the next tick after that tick is due: the
work since the last wake-up (a late wake-up included) took longer than what was left of the
period. This is what ROS's ``Rate.sleep()`` reports as a missed cycle (it returns false). As in
ROS the schedule is absolute (a wake-up a few ms late takes time from the next tick, not a new
start), and a loop more than one period behind starts its schedule again from now, so one stall
is one overrun (not one per tick run back to back to catch up). ``RunRecord.tick_work_s`` holds
each tick's work [s] (wake-up to the next wait), so a long tick can be told from a late wake-up.

Each tick: ``stack.command(t)`` (person > navigator > script, spider/runtime/command_source.py), the loop
commands of ``stack.pop_events()`` (mapping on/off, lidar mode, set pose), ``gait.step``, the
joint targets to the robot, the robot's clock to the next tick, new scans to the pose estimator,
then one ``spider.runtime.stream.Snapshot`` on the stream. The loop knows no viewer, recorder or progress
bar: they are observers of the stream.

Gait odometry runs in its own start frame; the loop puts it in the world frame at the spawn pose
(SLAM starts there too) and samples it, with the sim's ground truth when a truth provider is
given, at every scan's stamp (linear interpolation between ticks), so the estimator gets its
motion prior at the scan's time. The published pose is the estimator's latest pose composed with
the odometry since that scan.
"""

from __future__ import annotations

import array
import bisect
import math
import time
from dataclasses import dataclass, field, fields
from typing import Any, Callable, Protocol

import numpy as np

import se2
from spider.errors import SpiderError
from spider.runtime.stream import ScanEvent, Snapshot, StateStream, Truth
from spider.runtime.vocabulary import Command, GlobalLocalize, LidarMode, LoopCommand, ServoPower, SetMapping, SetPose


# ---- the loop's collaborators -------------------------------------------------------------------
class GaitLike(Protocol):
    """What the loop needs of a gait (gait.engine.GaitEngine is one)."""

    height_m: float  # coxa-axis height now [m] (slews up when the servos come on)
    phases: np.ndarray  # (8,) leg phases [0, 1)
    params: Any  # has body_height_m: the standing height [m]

    def step(self, command: Command | None, dt: float) -> np.ndarray:
        """Advance ``dt`` [s] under ``command`` -> joint targets (8, 3) [rad] (a fresh array)."""
        ...

    def odometry(self) -> tuple[np.ndarray, np.ndarray]:
        """Commanded body motion integrated: pose (3,) [m, m, rad] in the gait's start frame, covariance (3, 3)."""
        ...


class EstimatedPose(Protocol):
    stamp: float  # robot time of the scan it belongs to [s]
    pose: np.ndarray  # (3,) [m, m, rad], world frame


class PoseEstimator(Protocol):
    """The SLAM runner slot (spider/estimators/slam_runner.py), or a localisation runner on a saved map."""

    latest: EstimatedPose | None  # pose of the newest processed scan
    latest_map: Any  # slam.GridMap last made by request_map, or None
    loop_closures: int
    dropped: int  # scans dropped by a full queue

    def submit(self, event: ScanEvent) -> None:
        """One scan with its odometry prior; must not block the tick for long when paced."""
        ...

    def request_map(self, resolution_m: float) -> None:
        """Ask for a fresh ``latest_map`` at ``resolution_m`` [m/cell] (at once or soon)."""
        ...

    def debug(self) -> dict:
        """Matcher debug grids (correlation_grid, score_grid), possibly empty."""
        ...

    def finish(self) -> None:
        """Process what is queued and finish (final optimisation)."""
        ...


class TruthProvider(Protocol):
    """Sim-only ground truth, built by the session from the sim backend (spider/runtime/truth.py)."""

    def sample(self) -> Truth:
        """Ground truth now."""
        ...


# ---- configuration and results ------------------------------------------------------------------
@dataclass
class LoopConfig:
    """Timing of the loop; units in the names."""

    rate_hz: float = 50.0
    duration_s: float = 60.0  # robot time from the start [s]; inf: until a source is done
    pace: str = "sim"  # sim (as fast as it can), realtime (sim held to the wall clock), wall (real robot)
    power_on_at_start: bool = True
    # Maps and debug grids cost estimator time (in step: tick time), so they are made only for an
    # observer that shows them: the session sets these when one is attached (Session.want_maps).
    map_period_s: float = math.inf  # robot time between estimator.request_map calls [s]; inf: never
    map_resolution_m: float = 0.05
    debug_period_s: float = math.inf  # robot time between reads of the matcher's debug grids [s]; inf: never
    status_period_s: float = 1.0  # robot time between reads of the backend's status() [s]


@dataclass
class StageTimes:
    """Wall time spent per stage [s]."""

    command: float = 0.0
    gait: float = 0.0
    robot_io: float = 0.0  # command_joints, scans(), ground-truth reads
    physics: float = 0.0  # sleep_until: physics + lidar in the sim, waiting on the robot
    slam: float = 0.0  # estimator.submit, request_map, debug
    viz: float = 0.0  # observers of the stream other than the recorder (viewer, progress, ...)
    log: float = 0.0  # the recorder observer
    pacing: float = 0.0  # sleeping to hold real time
    publish: float = 0.0  # building the snapshot


class StageClock:
    """Lap timer over StageTimes: ``lap(name)`` adds the wall time since the previous lap to ``name``."""

    def __init__(self, stages: StageTimes) -> None:
        self.stages = stages
        self._t = time.perf_counter()

    def start(self) -> None:
        self._t = time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        setattr(self.stages, stage, getattr(self.stages, stage) + now - self._t)
        self._t = now


@dataclass
class RunRecord:
    """What one run collected, for outputs and metrics."""

    scan_stamps: list[float] = field(default_factory=list)
    odom_at_scan: list[np.ndarray] = field(default_factory=list)  # (3,) world frame
    truth_at_scan: list[np.ndarray] = field(default_factory=list)  # (3,) sim only
    ticks: int = 0
    overruns: int = 0  # paced runs: ticks that reached their wait after the next tick was due (module docstring)
    tick_work_s: array.array = field(default_factory=lambda: array.array("d"))  # paced runs: work per tick [s] (a flat array: nothing for the GC to walk)
    interrupted: bool = False  # Ctrl-C ended the run (the outputs are still written)
    t_end: float = 0.0  # robot time at the end [s]
    falls: int | None = None  # None without a truth provider
    sim_s: float = 0.0
    wall_s: float = 0.0
    cpu_s: float = 0.0  # CPU time of this process during the loop (all its threads) [s]
    stages: StageTimes = field(default_factory=StageTimes)
    ignored: list[LoopCommand] = field(default_factory=list)  # loop commands nothing here could act on


class PoseHistory:
    """(t, pose (3,)) samples; ``at(t)`` interpolates linearly (angles the short way round)."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.pose: list[np.ndarray] = []

    def add(self, t: float, pose: Any) -> None:
        self.t.append(float(t))
        self.pose.append(pose)

    def at(self, t: float) -> np.ndarray:
        i = bisect.bisect_left(self.t, t)
        if i <= 0:
            return np.array(self.pose[0], dtype=float)
        if i >= len(self.t):
            return np.array(self.pose[-1], dtype=float)
        t0, t1 = self.t[i - 1], self.t[i]
        a, b = np.asarray(self.pose[i - 1], dtype=float), np.asarray(self.pose[i], dtype=float)
        s = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
        d = se2.relative(a, b)
        return se2.compose(a, d * s)


def world_cov(spawn_yaw: float, cov: np.ndarray) -> np.ndarray:
    """Odometry covariance (3, 3) from the odometry start frame to the world frame."""
    c, s = np.cos(spawn_yaw), np.sin(spawn_yaw)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return r @ cov @ r.T


# ---- the loop -----------------------------------------------------------------------------------
class ControlLoop:
    """Runs one robot with one gait, command stack and pose estimator; publishes a Snapshot per tick.

    Args:
        robot: a ``spider.robot.hal.Robot``; ``set_lidar_mode(rate_hz, sector)`` and ``status() -> dict`` are
            used when the backend has them.
        gait: the gait engine.
        stack: a ``spider.runtime.command_source.CommandStack`` (anything with ``command(t)``, ``done``,
            ``pop_events()``, ``source_name``, ``status``, ``navigator``).
        estimator: the pose estimator (SLAM runner or localisation runner).
        stream: the state stream the snapshots go out on.
        spawn_pose: (3,) the world pose the estimator and the odometry start at.
        truth: sim ground truth, or None off the sim (then falls are not counted).
    """

    def __init__(self, robot: Any, gait: GaitLike, stack: Any, estimator: PoseEstimator, stream: StateStream,
                 spawn_pose: np.ndarray, config: LoopConfig | None = None, truth: TruthProvider | None = None) -> None:
        self.robot, self.gait, self.stack, self.estimator, self.stream = robot, gait, stack, estimator, stream
        self.spawn = np.asarray(spawn_pose, dtype=float)
        self.config = config or LoopConfig()
        self.truth = truth
        self.record = RunRecord(falls=0 if truth is not None else None)
        self.clock = StageClock(self.record.stages)
        self.odom = PoseHistory()
        self.truth_history = PoseHistory()
        self.powered = False
        self.mapping = True  # scans go to the estimator only while mapping (SetMapping)
        self.distance_m = 0.0
        self._fallen = False
        self._last_xy: np.ndarray | None = None
        self._truth_now: Truth | None = None
        self._odom_at_last_scan: tuple[np.ndarray, np.ndarray] = (np.zeros(3), np.zeros((3, 3)))  # gait (pose, cov), start frame
        # optional backend features, looked up once
        self._set_lidar_mode: Callable[..., Any] | None = getattr(robot, "set_lidar_mode", None)
        self._robot_status: Callable[[], dict] | None = getattr(robot, "status", None)
        self._handle: Callable[[Any], Any] | None = getattr(estimator, "handle", None)
        self._extra: Callable[[], Any] | None = getattr(estimator, "extra", None)
        nav = getattr(stack, "navigator", None)
        self._nav_status: Callable[[], Any] | None = getattr(nav, "status_dict", None) if nav is not None else None
        # what the snapshots carry along
        self._latest_scan: ScanEvent | None = None
        self._scan_seq = 0
        self._slam_latest: Any = None
        self._slam_seq = 0
        self._odom_at_slam: np.ndarray | None = None
        self._map: Any = None
        self._map_seq = 0
        self._debug: dict | None = None
        self._debug_seq = 0
        self._backend_status: dict = {}
        self._lidar_mode: Any = None  # what the backend's set_lidar_mode last returned
        self._refusal: str | None = None  # why the last loop command was refused
        self._next_map = self._next_debug = self._next_status = -math.inf

    # ---- one run ------------------------------------------------------------------------------
    def run(self) -> RunRecord:
        """Tick until the duration is over, a source is done or Ctrl-C; returns what was collected."""
        robot, rec = self.robot, self.record
        dt = 1.0 / self.config.rate_hz
        self.t_start = t_start = robot.now()
        wall_start, cpu_start = time.perf_counter(), time.process_time()
        self._sample(t_start)
        try:
            self._ticks(t_start, wall_start, dt)
        except KeyboardInterrupt:
            rec.interrupted = True
        rec.t_end = robot.now()
        rec.sim_s = rec.t_end - t_start
        rec.wall_s = time.perf_counter() - wall_start
        rec.cpu_s = time.process_time() - cpu_start
        return rec

    def _ticks(self, t_start: float, wall_start: float, dt: float) -> None:
        """The 50 Hz ticks until the duration is over or a source is done."""
        cfg, robot, rec, clock = self.config, self.robot, self.record, self.clock
        k = 0
        woke = time.perf_counter()  # end of the last wait (paced runs: a tick's work runs from here to the next wait)
        while not self.stack.done and robot.now() - t_start < cfg.duration_s - 1e-9:
            t = robot.now()
            clock.start()
            command = self.stack.command(t - t_start)
            if k == 0 and cfg.power_on_at_start and not isinstance(command, ServoPower):
                command = ServoPower(True)  # the first tick switches the servos on
            self._dispatch(self.stack.pop_events())
            clock.lap("command")
            # gait -> joint targets (a power switch: the gait's sit/limp pose first, then the servos)
            q = self.gait.step(command, dt)
            clock.lap("gait")
            robot.command_joints(q)
            if isinstance(command, ServoPower) and command.on != self.powered:
                robot.set_servo_power(command.on)
                self.powered = command.on
            clock.lap("robot_io")
            # step / wait to the next tick
            k += 1
            tick_t = t_start + k * dt
            if cfg.pace == "wall":  # the robot's clock is the wall clock: sleep_until is the wait
                rec.tick_work_s.append(time.perf_counter() - woke)
                if robot.now() > tick_t:  # due already: an overrun; skip to the next tick ahead
                    rec.overruns += 1
                    k = int(np.ceil((robot.now() - t_start) / dt))
                    tick_t = t_start + k * dt
            robot.sleep_until(tick_t)
            clock.lap("physics")
            if cfg.pace == "wall":
                woke = time.perf_counter()
            elif cfg.pace == "realtime":  # sleep_until stepped the physics (work); the wait is the sleep here
                now_w = time.perf_counter()
                due = wall_start + (tick_t - t_start)
                rec.tick_work_s.append(now_w - woke)
                if now_w <= due:
                    time.sleep(due - now_w)
                else:
                    rec.overruns += 1
                    if now_w > due + dt:  # more than a period behind: the schedule starts again from now (as ROS's Rate)
                        wall_start += now_w - due
                woke = time.perf_counter()
                clock.lap("pacing")
            now = robot.now()
            self._sample(now)
            events = self._handle_scans()
            self._watch_falls()
            clock.lap("robot_io")
            self._refresh(now)
            clock.lap("slam")
            rec.ticks += 1
            snap = self._snapshot(now, command, q, events)
            clock.lap("publish")
            self.stream.publish(snap)
            clock.lap("viz")

    # ---- stages -------------------------------------------------------------------------------
    def _dispatch(self, events: list[LoopCommand]) -> None:
        """Loop commands from the stack: mapping flag, lidar mode, pose for the estimator."""
        for e in events:
            if isinstance(e, SetMapping):
                self.mapping = bool(e.on)
            elif isinstance(e, LidarMode) and self._set_lidar_mode is not None:
                try:
                    self._lidar_mode = self._set_lidar_mode(e.rate_hz, e.sector)
                except SpiderError as exc:  # a mode the backend cannot do: refused, counted, the run goes on
                    self.record.ignored.append(e)
                    self._refusal = f"{e}: {exc}"
            elif isinstance(e, (SetPose, GlobalLocalize)) and self._handle is not None:
                self._handle(e)
            else:
                self.record.ignored.append(e)

    def _sample(self, t: float) -> None:
        """Gait odometry (its start frame) and ground truth at robot time ``t`` (cheap: every tick)."""
        self.odom.add(t, self.gait.odometry()[0])
        if self.truth is not None:
            self._truth_now = self.truth.sample()
            self.truth_history.add(t, self._truth_now.pose)

    def _handle_scans(self) -> tuple[ScanEvent, ...]:
        scans = self.robot.scans()
        if not scans:
            return ()
        # the motion prior's uncertainty is that of the motion since the previous scan (DESIGN.md; the
        # cumulative dead-reckoning covariance would widen every search after a long walk): read the
        # gait's (pose, cov) at this tick and take the increment since the tick of the last scans
        pose_now, cov_now = self.gait.odometry()
        prev_pose, prev_cov = self._odom_at_last_scan
        self._odom_at_last_scan = (np.array(pose_now, dtype=float), np.array(cov_now, dtype=float))
        cov_w = world_cov(float(self.spawn[2]), se2.increment_cov(prev_pose, prev_cov, pose_now, cov_now))
        events = []
        for scan in scans:
            odom = se2.compose(self.spawn, self.odom.at(scan.stamp))
            truth = self.truth_history.at(scan.stamp) if self.truth is not None else None
            event = ScanEvent(scan=scan, odom=odom, odom_cov=cov_w, truth=truth)
            events.append(event)
            self.record.scan_stamps.append(float(scan.stamp))
            self.record.odom_at_scan.append(odom)
            if truth is not None:
                self.record.truth_at_scan.append(truth)
            self.clock.lap("robot_io")
            if self.mapping:
                self.estimator.submit(event)
            self.clock.lap("slam")
            latest = self.estimator.latest
            self._walked(truth if truth is not None else (latest.pose if latest is not None else odom))
        self._latest_scan = events[-1]
        self._scan_seq += len(events)
        return tuple(events)

    def _walked(self, pose: np.ndarray) -> None:
        xy = np.asarray(pose[:2], dtype=float)
        if self._last_xy is not None:
            self.distance_m += float(np.hypot(*(xy - self._last_xy)))
        self._last_xy = xy

    def _watch_falls(self) -> None:
        """Count falls in the sim: powered, standing height reached, then the body is down or tipped (spider/robot/fall.py)."""
        tr = self._truth_now
        if tr is None or not self.powered:
            return
        up = self.gait.height_m >= 0.9 * self.gait.params.body_height_m
        down = up and tr.fallen
        if down and not self._fallen:
            self.record.falls += 1
        self._fallen = down

    def _refresh(self, t: float) -> None:
        """The slower parts of the snapshot: the estimator's map and debug grids, the backend's status."""
        cfg, est = self.config, self.estimator
        latest = est.latest
        if latest is not self._slam_latest:
            self._slam_latest = latest
            self._slam_seq += 1
            self._odom_at_slam = self.odom.at(latest.stamp) if latest is not None else None
        if latest is not None and cfg.map_period_s < math.inf and t + 1e-9 >= self._next_map:
            self._next_map = t + cfg.map_period_s
            est.request_map(cfg.map_resolution_m)
        grid = est.latest_map
        if grid is not None and grid is not self._map:
            self._map = grid
            self._map_seq += 1
        if latest is not None and cfg.debug_period_s < math.inf and t + 1e-9 >= self._next_debug:
            self._next_debug = t + cfg.debug_period_s
            debug = est.debug() or None
            if debug and any(v is not None for v in debug.values()) and debug is not self._debug:
                self._debug = debug
                self._debug_seq += 1
        if self._robot_status is not None and t + 1e-9 >= self._next_status:
            self._next_status = t + cfg.status_period_s
            self._backend_status = self._robot_status()

    def _snapshot(self, t: float, command: Command, q: np.ndarray, scans: tuple[ScanEvent, ...]) -> Snapshot:
        odom_gait = self.odom.pose[-1]
        odom = se2.compose(self.spawn, odom_gait)
        latest = self._slam_latest
        if latest is not None:
            pose = se2.compose(latest.pose, se2.relative(self._odom_at_slam, odom_gait))
        else:
            pose = odom
        rec, est = self.record, self.estimator
        status = {
            "elapsed_s": t - self.t_start, "ticks": rec.ticks, "overruns": rec.overruns, "dropped_scans": est.dropped,
            "loop_closures": est.loop_closures, "falls": rec.falls, "distance_m": self.distance_m,
            "note": getattr(self.stack, "status", ""),
        }
        if self._backend_status:
            status["backend"] = self._backend_status
        if self._lidar_mode is not None:
            status["lidar_mode"] = self._lidar_mode
        if self._refusal is not None:
            status["refused"] = self._refusal
        return Snapshot(
            t=t, tick=rec.ticks, command=command, source=getattr(self.stack, "source_name", ""), q=q,
            phases=np.array(self.gait.phases, dtype=float), powered=self.powered, pose=pose, odom=odom, scans=scans,
            latest_scan=self._latest_scan, scan_seq=self._scan_seq,
            slam_pose=None if latest is None else np.asarray(latest.pose, dtype=float),
            slam_stamp=None if latest is None else float(latest.stamp), slam_seq=self._slam_seq,
            map=self._map, map_seq=self._map_seq, debug=self._debug, debug_seq=self._debug_seq, mapping=self.mapping,
            nav=self._nav_status() if self._nav_status is not None else None,
            localization=self._extra() if self._extra is not None else None,
            status=status, truth=self._truth_now,
        )


def stage_dict(stages: StageTimes) -> dict[str, float]:
    """Stage times as a plain dict [s] (metrics.json's stage_wall_s)."""
    return {f.name: getattr(stages, f.name) for f in fields(stages)}


def scan_points(scan: Any) -> np.ndarray:
    """Valid returns of a scan as points (N, 2) [m] in the sensor frame."""
    ok = np.isfinite(scan.ranges)
    r, a = scan.ranges[ok], scan.angles[ok]
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)

