"""The control loop of docs/design.md: command stack -> gait -> robot, every scan -> pose estimator, one snapshot out.

One loop for every run: `spider run`, teleop, the station, the link, and every evaluation in the
sim (spider_eval configures this same loop). Each tick, on the robot's clock, reads as the design's
seven lines (``_tick``)::

    command = stack.command(t)            # person > navigator > script; loop commands dispatched
    q = gait.step(command, dt)
    robot.command_joints(q)
    pace.wait(next tick)                  # sim: step physics; realtime / wall: hold the wall clock
    events = feed.events(robot.scans())   # each scan with its motion prior at its stamp
    estimator.submit(event) ...
    stream.publish(snapshot)

How the loop waits is a strategy (spider/runtime/pacing.py); how a scan gets its odometry prior is
the scan feed (spider/runtime/scan_feed.py). The loop knows no estimator, navigator, viewer or
recorder by name: they fill the protocols of spider/runtime/protocols.py or watch the stream.
Evaluation schedules actions at robot times with ``at`` (teleport, place a box, send a goal) and
ends a run early with ``run(until=...)``; a later ``run`` goes on where the last one stopped.

The published pose is the estimator's latest pose composed with the odometry since that scan.
"""

from __future__ import annotations

import array
import bisect
import math
import time
from dataclasses import dataclass, field, fields
from typing import Callable

import numpy as np

import se2
from gait.lost_legs import MIN_LEGS
from spider.errors import SpiderError
from spider.robot.hal import CONTROL_RATE_HZ, BackendStatus, LidarModeControl, Robot
from spider.runtime.pacing import make_pace
from spider.runtime.protocols import (
    CommandStackLike, GaitLike, HandlesLoopCommands, NavigatorStatus, PoseEstimator, ReportsView, TruthProvider,
)
from spider.runtime.scan_feed import ScanFeed
from spider.runtime.stream import ScanEvent, Snapshot, StateStream
from spider.runtime.vocabulary import (
    Command, GlobalLocalize, LegLost, LidarMode, LoopCommand, ServoPower, SetMapping, SetPose, leg_index,
)

Action = Callable[["ControlLoop"], object]  # something evaluation does to the run at a given time


# ---- configuration and results ------------------------------------------------------------------
@dataclass
class LoopConfig:
    """Timing of the loop; units in the names."""

    rate_hz: float = CONTROL_RATE_HZ
    duration_s: float = 60.0  # robot time from the start [s]; inf: until a source is done
    pace: str = "sim"  # sim (as fast as it can), realtime (sim held to the wall clock), wall (real robot)
    power_on_at_start: bool = True
    # Maps and debug grids cost estimator time (in step: tick time), so they are made only for an
    # observer that shows them: the session sets these when one is attached (Session.want_maps).
    map_period_s: float = math.inf  # robot time between estimator.request_map calls [s]; inf: never
    map_resolution_m: float = 0.05
    debug_period_s: float = math.inf  # robot time between reads of the matcher's debug grids [s]; inf: never
    status_period_s: float = 1.0  # robot time between reads of the backend's status() [s]
    adapt: bool = False  # take the twin's offers on its own (--adapt): "walk without L3" becomes LegLost(L3)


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
    pacing: float = 0.0  # sleeping to hold real time (realtime pace)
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
    overruns: int = 0  # paced runs: ticks that reached their wait after they were due (spider/runtime/pacing.py)
    tick_work_s: array.array = field(default_factory=lambda: array.array("d"))  # paced runs: work per tick [s]
    interrupted: bool = False  # Ctrl-C ended the run (the outputs are still written)
    t_end: float = 0.0  # robot time at the end [s]
    falls: int | None = None  # None without a truth provider
    sim_s: float = 0.0
    wall_s: float = 0.0
    cpu_s: float = 0.0  # CPU time of this process during the loop (all its threads) [s]
    stages: StageTimes = field(default_factory=StageTimes)
    ignored: list[LoopCommand] = field(default_factory=list)  # loop commands nothing here could act on
    min_stability_margin_m: float = math.inf  # least static stability margin while powered and standing [m]
    adapted: list[dict] = field(default_factory=list)  # offers of the twin taken (--adapt): {t_s, action, leg, diagnosis_t_s}


# ---- the loop -----------------------------------------------------------------------------------
class ControlLoop:
    """Runs one robot with one gait, command stack and pose estimator; publishes a Snapshot per tick.

    Args:
        robot: any backend of the contract; its optional ``LidarModeControl`` and ``BackendStatus``
            capabilities are used when it has them.
        gait: the gait engine.
        stack: the command stack (person > navigator > script).
        estimator: the pose estimator (SLAM runner or localisation runner).
        stream: the state stream the snapshots go out on.
        spawn_pose: (3,) the world pose the estimator and the odometry start at.
        truth: sim ground truth, or None off the sim (then falls are not counted).
        twin: anything with ``status_dict() -> dict`` (the shadow twin; the navigator's status protocol), put into ``Snapshot.twin``;
            with ``config.adapt`` its diagnosis' ``offer`` is taken (``_adapt``).
    """

    def __init__(self, robot: Robot, gait: GaitLike, stack: CommandStackLike, estimator: PoseEstimator,
                 stream: StateStream, spawn_pose: np.ndarray, config: LoopConfig | None = None,
                 truth: TruthProvider | None = None, twin: NavigatorStatus | None = None) -> None:
        self.robot, self.gait, self.stack, self.estimator, self.stream = robot, gait, stack, estimator, stream
        self.spawn = np.asarray(spawn_pose, dtype=float)
        self.config = config or LoopConfig()
        self.dt = 1.0 / self.config.rate_hz
        self.truth = truth
        self.twin = twin
        self.pace = make_pace(self.config.pace, self.dt)
        self.record = RunRecord(falls=0 if truth is not None else None)
        self.record.tick_work_s = self.pace.tick_work_s
        self.clock = StageClock(self.record.stages)
        self.feed = ScanFeed(gait, self.spawn, truth)
        self.powered = False
        self.mapping = True  # scans go to the estimator only while mapping (SetMapping)
        self.distance_m = 0.0
        self.t_start: float | None = None  # robot time of the first tick [s]
        self._k = 0  # ticks since the start (the schedule: t_start + k dt)
        self._actions: list[tuple[float, int, Action]] = []  # (run time [s], order, action), sorted
        self._fallen = False
        self._last_xy: np.ndarray | None = None
        # optional capabilities, looked up once
        self._lidar: LidarModeControl | None = robot if isinstance(robot, LidarModeControl) else None
        self._backend: BackendStatus | None = robot if isinstance(robot, BackendStatus) else None
        self._handler: HandlesLoopCommands | None = estimator if isinstance(estimator, HandlesLoopCommands) else None
        self._view: ReportsView | None = estimator if isinstance(estimator, ReportsView) else None
        nav = stack.navigator
        self._nav: NavigatorStatus | None = nav if isinstance(nav, NavigatorStatus) else None
        # what the snapshots carry along
        self._latest_scan: ScanEvent | None = None
        self._scan_seq = 0
        self._slam_latest = None
        self._slam_seq = 0
        self._odom_at_slam: np.ndarray | None = None
        self._map = None
        self._map_seq = 0
        self._debug: dict | None = None
        self._debug_seq = 0
        self._backend_status: dict = {}
        self._lidar_mode: object = None  # what the backend's set_lidar_mode last returned
        self._refusal: str | None = None  # why the last loop command was refused
        self._diagnosis_seen: object = None  # the twin's diagnosis entry whose offer was last looked at (--adapt)
        self._next_map = self._next_debug = self._next_status = -math.inf

    @property
    def odom(self):  # noqa: ANN201 - the feed's PoseHistory of gait odometry (its start frame)
        return self.feed.odom

    def replace_gait(self, gait: GaitLike) -> None:
        """Walk on with another gait engine from the next tick (call it on the loop's thread, robot standing).

        The loop and its scan feed read odometry from the same engine, so both are switched at once;
        the caller hands the new engine the old one's odometry so SLAM's priors go on without a jump."""
        self.gait = self.feed.gait = gait

    # ---- runs ---------------------------------------------------------------------------------
    def at(self, t_s: float, action: Action) -> None:
        """Run ``action(loop)`` once at the top of the first tick at or after run time ``t_s`` [s]."""
        bisect.insort(self._actions, (float(t_s), len(self._actions), action), key=lambda a: (a[0], a[1]))

    def run(self, duration_s: float | None = None, until: Callable[[], bool] | None = None) -> RunRecord:
        """Tick until the duration is over, a source is done, ``until()`` or Ctrl-C; returns what was collected.

        ``duration_s``: robot time for this call [s] (default: the config's, from the start). A later
        call goes on from where this one stopped, on the same schedule.
        """
        robot, rec = self.robot, self.record
        first = self.t_start is None
        if first:
            self.t_start = robot.now()
            self.pace.start(self.t_start)
            self.feed.sample(self.t_start)
        end = self.t_start + self.config.duration_s if duration_s is None else robot.now() + duration_s
        wall0, cpu0, t0 = time.perf_counter(), time.process_time(), robot.now()
        try:
            while not self.stack.done and robot.now() < end - 1e-9:
                self._tick()
                if until is not None and until():
                    break
        except KeyboardInterrupt:
            rec.interrupted = True
        rec.t_end = robot.now()
        rec.sim_s += rec.t_end - t0
        rec.wall_s += time.perf_counter() - wall0
        rec.cpu_s += time.process_time() - cpu0
        return rec

    def _tick(self) -> None:
        """One tick: the seven lines of the module docstring, with each stage's wall time."""
        clock = self.clock
        t = self.robot.now()
        clock.start()
        self._run_actions(t - self.t_start)
        command = self._command(t)
        clock.lap("command")
        q = self.gait.step(command, self.dt)
        clock.lap("gait")
        self._actuate(command, q)
        clock.lap("robot_io")
        self._wait()
        now = self.robot.now()
        events = self._scans(now)
        self._refresh(now)
        clock.lap("slam")
        self.record.ticks += 1
        snap = self._snapshot(now, command, q, events)
        clock.lap("publish")
        self.stream.publish(snap)
        clock.lap("viz")

    # ---- stages -------------------------------------------------------------------------------
    def _run_actions(self, run_t: float) -> None:
        while self._actions and self._actions[0][0] <= run_t + 1e-9:
            self._actions.pop(0)[2](self)

    def _command(self, t: float) -> Command | None:
        """The stack's command in force; its loop commands acted on (mapping, lidar mode, pose)."""
        command = self.stack.command(t - self.t_start)
        if self._k == 0 and self.config.power_on_at_start and not isinstance(command, ServoPower):
            command = ServoPower(True)  # the first tick switches the servos on
        self._dispatch(self.stack.pop_events())
        if self.config.adapt and self.twin is not None and self._k > 0:
            command = self._adapt(t, command)
        return command

    def _adapt(self, t: float, command: Command | None) -> Command | None:
        """--adapt: a new diagnosis offering "walk without L3" makes this tick's command LegLost(L3), once.

        The stack's gait command is held by its source and given again next tick, so the one tick it
        yields costs nothing; the gait stops, folds the leg and walks on (gait/engine.py). An offer the
        gait cannot take (too few legs left) is refused and said in the status, as a refused loop command is.
        """
        diag = self.twin.status_dict().get("diagnosis")
        if not isinstance(diag, dict) or diag is self._diagnosis_seen or not diag.get("offer"):
            return command
        self._diagnosis_seen = diag
        offer = diag["offer"]
        leg = leg_index(offer["leg"])
        if leg in self.gait.lost_legs:
            return command  # taken already (a later diagnosis naming the same leg)
        if len(set(self.gait.lost_legs) | {leg}) > 8 - MIN_LEGS:
            self._refusal = f"{offer['action']}: refused, a statically stable gait needs {MIN_LEGS} legs"
            return command
        self.record.adapted.append({"t_s": round(float(t), 3), "action": str(offer["action"]), "leg": str(offer["leg"]),
                                    "diagnosis_t_s": diag.get("t_s")})
        return LegLost(leg)

    def _actuate(self, command: Command | None, q: np.ndarray) -> None:
        """Joint targets to the robot; a power switch after the gait's sit/limp pose went out."""
        self.robot.command_joints(q)
        if isinstance(command, ServoPower) and command.on != self.powered:
            self.robot.set_servo_power(command.on)
            self.powered = command.on

    def _wait(self) -> None:
        """The robot's clock to the next tick, as the pace strategy waits for it."""
        slept = self.pace.slept_s
        waited, overran = self.pace.wait(self.robot, self.t_start + (self._k + 1) * self.dt)
        self._k = int(round((waited - self.t_start) / self.dt))
        self.record.overruns += int(overran)
        held = self.pace.slept_s - slept  # holding the wall clock is pacing, not physics
        self.clock.lap("physics")
        self.record.stages.physics -= held
        self.record.stages.pacing += held

    def _dispatch(self, events: list[LoopCommand]) -> None:
        """Loop commands from the stack: mapping flag, lidar mode, pose for the estimator."""
        for e in events:
            if isinstance(e, SetMapping):
                self.mapping = bool(e.on)
            elif isinstance(e, LidarMode) and self._lidar is not None:
                try:
                    self._lidar_mode = self._lidar.set_lidar_mode(e.rate_hz, e.sector)
                except SpiderError as exc:  # a mode the backend cannot do: refused, counted, the run goes on
                    self.record.ignored.append(e)
                    self._refusal = f"{e}: {exc}"
            elif isinstance(e, (SetPose, GlobalLocalize)) and self._handler is not None:
                self._handler.handle(e)
            else:
                self.record.ignored.append(e)

    def _scans(self, now: float) -> tuple[ScanEvent, ...]:
        """Odometry and truth sampled; new scans with their priors to the estimator (while mapping)."""
        clock, rec = self.clock, self.record
        self.feed.sample(now)
        events = self.feed.events(self.robot.scans())
        clock.lap("robot_io")
        for event in events:
            rec.scan_stamps.append(float(event.scan.stamp))
            rec.odom_at_scan.append(event.odom)
            if event.truth is not None:
                rec.truth_at_scan.append(event.truth)
            if self.mapping:
                self.estimator.submit(event)
            latest = self.estimator.latest
            self._walked(event.truth if event.truth is not None else (latest.pose if latest is not None else event.odom))
        clock.lap("slam")
        self._watch_falls()
        if events:
            self._latest_scan = events[-1]
            self._scan_seq += len(events)
        clock.lap("robot_io")
        return tuple(events)

    def _walked(self, pose: np.ndarray) -> None:
        xy = np.asarray(pose[:2], dtype=float)
        if self._last_xy is not None:
            self.distance_m += float(np.hypot(*(xy - self._last_xy)))
        self._last_xy = xy

    def _watch_falls(self) -> None:
        """Count falls in the sim: powered, standing height reached, then the body is down or tipped (spider/robot/fall.py)."""
        tr = self.feed.truth_now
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
            self._odom_at_slam = self.feed.odom.at(latest.stamp) if latest is not None else None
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
        if self._backend is not None and t + 1e-9 >= self._next_status:
            self._next_status = t + cfg.status_period_s
            self._backend_status = self._backend.status()

    def _snapshot(self, t: float, command: Command | None, q: np.ndarray, scans: tuple[ScanEvent, ...]) -> Snapshot:
        odom_gait = self.feed.odom.pose[-1]
        odom = se2.compose(self.spawn, odom_gait)
        latest = self._slam_latest
        pose = odom if latest is None else se2.compose(latest.pose, se2.relative(self._odom_at_slam, odom_gait))
        rec, est = self.record, self.estimator
        margin = float(self.gait.stability_margin_m)
        if self.powered and self.gait.height_m >= 0.9 * self.gait.params.body_height_m and margin == margin:
            rec.min_stability_margin_m = min(rec.min_stability_margin_m, margin)
        status = {
            "elapsed_s": t - self.t_start, "ticks": rec.ticks, "overruns": rec.overruns, "dropped_scans": est.dropped,
            "loop_closures": est.loop_closures, "falls": rec.falls, "distance_m": self.distance_m,
            "stability_margin_m": margin, "lost_legs": list(self.gait.lost_legs), "note": self.stack.status,
            # lost legs that cannot be lifted (femur limp or stuck): trailed along the walk, never support
            "dragging_legs": [leg for leg in self.gait.lost_legs if leg in self.gait.params.dragging_legs],
        }
        if self._backend_status:
            status["backend"] = self._backend_status
        if self._lidar_mode is not None:
            status["lidar_mode"] = self._lidar_mode
        if self._refusal is not None:
            status["refused"] = self._refusal
        if rec.adapted:
            status["adapted"] = rec.adapted
        return Snapshot(
            t=t, tick=rec.ticks, command=command, source=self.stack.source_name, q=q,
            phases=np.array(self.gait.phases, dtype=float), powered=self.powered, pose=pose, odom=odom, scans=scans,
            latest_scan=self._latest_scan, scan_seq=self._scan_seq,
            slam_pose=None if latest is None else np.asarray(latest.pose, dtype=float),
            slam_stamp=None if latest is None else float(latest.stamp), slam_seq=self._slam_seq,
            map=self._map, map_seq=self._map_seq, debug=self._debug, debug_seq=self._debug_seq, mapping=self.mapping,
            nav=self._nav.status_dict() if self._nav is not None else None,
            localization=self._view.extra() if self._view is not None else None,
            status=status, truth=self.feed.truth_now, twin=self.twin.status_dict() if self.twin is not None else None,
        )


def stage_dict(stages: StageTimes) -> dict[str, float]:
    """Stage times as a plain dict [s] (metrics.json's stage_wall_s)."""
    return {f.name: getattr(stages, f.name) for f in fields(stages)}
