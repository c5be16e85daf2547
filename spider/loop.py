"""The control loop of DESIGN.md: commands -> gait -> robot, every scan -> SLAM, then viz and logging.

One loop for every backend. 50 Hz ticks on the robot's clock; in the sim ``sleep_until`` steps
physics, so a headless run goes as fast as it can (``pace="sim"``), or is held to the wall clock
(``pace="realtime"``); on the real robot and over the link the robot's clock is the wall clock
(``pace="wall"``). Paced runs count tick overruns (a tick's work ran past the next tick's time).

Gait odometry runs in its own start frame; the loop puts it in the world frame at the spawn pose
(SLAM starts there too) and samples it, with the sim's ground truth, at every scan's stamp
(linear interpolation between ticks), so SLAM gets its motion prior at the scan's time.
"""

from __future__ import annotations

import bisect
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from slam import se2
from spider.vocabulary import Command, ServoPower

FALL_HEIGHT_M = 0.06  # body origin below this (powered, standing height reached): a fall
FALL_TILT_RAD = np.deg2rad(30.0)


@dataclass
class LoopConfig:
    """Timing of the loop; units in the names."""

    rate_hz: float = 50.0
    duration_s: float = 60.0  # robot time from the start [s]; inf: until the source is done
    pace: str = "sim"  # sim (as fast as it can), realtime (sim held to the wall clock), wall (real robot)
    power_on_at_start: bool = True


@dataclass
class StageTimes:
    """Wall time spent per stage [s]."""

    command: float = 0.0
    gait: float = 0.0
    robot_io: float = 0.0  # command_joints, scans(), ground-truth reads
    physics: float = 0.0  # sleep_until: physics + lidar in the sim, waiting on the robot
    slam: float = 0.0
    viz: float = 0.0
    log: float = 0.0  # recorder
    pacing: float = 0.0  # sleeping to hold real time


@dataclass
class RunRecord:
    """What one run collected, for outputs and metrics."""

    scan_stamps: list[float] = field(default_factory=list)
    odom_at_scan: list[np.ndarray] = field(default_factory=list)  # (3,) world frame
    truth_at_scan: list[np.ndarray] = field(default_factory=list)  # (3,) sim only
    ticks: int = 0
    overruns: int = 0
    interrupted: bool = False  # Ctrl-C ended the run (the outputs are still written)
    t_end: float = 0.0  # robot time at the end [s]
    falls: int | None = None
    sim_s: float = 0.0
    wall_s: float = 0.0
    cpu_s: float = 0.0  # CPU time of this process during the loop (all its threads) [s]
    stages: StageTimes = field(default_factory=StageTimes)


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


class ControlLoop:
    """Runs one robot with one gait engine, command source, SLAM runner, viewer and recorder."""

    def __init__(self, robot: Any, gait: Any, source: Any, slam: Any, viewer: Any, recorder: Any, progress: Any,
                 spawn_pose: np.ndarray, config: LoopConfig | None = None) -> None:
        self.robot, self.gait, self.source, self.slam = robot, gait, source, slam
        self.viewer, self.recorder, self.progress = viewer, recorder, progress
        self.spawn = np.asarray(spawn_pose, dtype=float)
        self.config = config or LoopConfig()
        self.truth = getattr(robot, "true_pose", None)  # sim-only ground truth (evaluation only)
        self.record = RunRecord(falls=0 if hasattr(robot, "body_height") else None)
        self.odom = PoseHistory()
        self.truth_history = PoseHistory()
        self.powered = False
        self._fallen = False
        self.distance_m = 0.0
        self._last_xy: np.ndarray | None = None

    # ---- one run ------------------------------------------------------------------------------
    def run(self) -> RunRecord:
        """Tick until the duration is over, the source is done or Ctrl-C; returns what was collected."""
        robot, rec = self.robot, self.record
        dt = 1.0 / self.config.rate_hz
        t_start = robot.now()
        wall_start, cpu_start = time.perf_counter(), time.process_time()
        self._sample(t_start)
        try:
            self._ticks(t_start, wall_start, dt)
        except KeyboardInterrupt:
            rec.interrupted = True
        self.progress.update(robot.now() - t_start, len(rec.scan_stamps), self.slam.loop_closures, self.distance_m, force=True)
        rec.t_end = robot.now()
        rec.sim_s = rec.t_end - t_start
        rec.wall_s = time.perf_counter() - wall_start
        rec.cpu_s = time.process_time() - cpu_start
        return rec

    def _ticks(self, t_start: float, wall_start: float, dt: float) -> None:
        """The 50 Hz ticks until the duration is over or the source is done."""
        cfg, robot, rec, st = self.config, self.robot, self.record, self.record.stages
        k = 0
        last_command: Command | None = None
        while not self.source.done and robot.now() - t_start < cfg.duration_s - 1e-9:
            t = robot.now()
            # command for this tick
            t0 = time.perf_counter()
            command = self.source.command(t - t_start)
            if k == 0 and cfg.power_on_at_start and not isinstance(command, ServoPower):
                command = ServoPower(True)  # the first tick switches the servos on
            t1 = time.perf_counter()
            st.command += t1 - t0
            if command != last_command:
                self.recorder.command(t, command)
                last_command = command
            # gait -> joint targets (a power switch: the gait's sit/limp pose first, then the servos)
            q = self.gait.step(command, dt)
            t2 = time.perf_counter()
            st.gait += t2 - t1
            robot.command_joints(q)
            if isinstance(command, ServoPower) and command.on != self.powered:
                robot.set_servo_power(command.on)
                self.powered = command.on
            st.robot_io += time.perf_counter() - t2
            # step / wait to the next tick
            k += 1
            tick_t = t_start + k * dt
            t3 = time.perf_counter()
            if cfg.pace == "wall" and robot.now() > tick_t:
                rec.overruns += 1
                k = int(np.ceil((robot.now() - t_start) / dt))
                tick_t = t_start + k * dt
            robot.sleep_until(tick_t)
            t4 = time.perf_counter()
            st.physics += t4 - t3
            if cfg.pace == "realtime":
                lag = wall_start + (tick_t - t_start) - time.perf_counter()
                if lag > 0:
                    time.sleep(lag)
                elif lag < -dt:
                    rec.overruns += 1
                st.pacing += time.perf_counter() - t4
            self._sample(robot.now())
            self._handle_scans()
            t5 = time.perf_counter()
            if k % 5 == 0:  # 10 Hz is plenty to see a fall
                self._watch_falls()
            st.robot_io += time.perf_counter() - t5
            t6 = time.perf_counter()
            self.viewer.tick(robot.now(), q, self.gait.phases, self._body_pose, robot)
            st.viz += time.perf_counter() - t6
            rec.ticks += 1
            self.progress.update(robot.now() - t_start, len(rec.scan_stamps), self.slam.loop_closures, self.distance_m,
                                 getattr(self.source, "status", ""))

    # ---- stages -------------------------------------------------------------------------------
    def _sample(self, t: float) -> None:
        """Gait odometry (its start frame) and ground truth at robot time ``t`` (cheap: every tick)."""
        self.odom.add(t, self.gait.odometry()[0])
        if self.truth is not None:
            self.truth_history.add(t, self.truth())

    def _handle_scans(self) -> None:
        st = self.record.stages
        t0 = time.perf_counter()
        scans = self.robot.scans()
        st.robot_io += time.perf_counter() - t0
        if not scans:
            return
        _, cov = self.gait.odometry()
        cov_w = world_cov(float(self.spawn[2]), cov)
        for scan in scans:
            odom = se2.compose(self.spawn, self.odom.at(scan.stamp))
            truth = self.truth_history.at(scan.stamp) if self.truth is not None else None
            self.record.scan_stamps.append(float(scan.stamp))
            self.record.odom_at_scan.append(odom)
            if truth is not None:
                self.record.truth_at_scan.append(truth)
            t1 = time.perf_counter()
            if self.source.mapping:
                self.slam.submit(scan, odom, cov_w)
            t2 = time.perf_counter()
            st.slam += t2 - t1
            self.recorder.scan(scan, odom, cov_w, truth)
            t3 = time.perf_counter()
            st.log += t3 - t2
            self._walked(truth if truth is not None else (self.slam.latest.pose if self.slam.latest is not None else odom))
            self.viewer.scan(scan.stamp, _scan_points(scan))
            self.viewer.slam(scan.stamp, self.slam, self.truth_history.pose if self.truth is not None else None)
            st.viz += time.perf_counter() - t3

    def _walked(self, pose: np.ndarray) -> None:
        xy = np.asarray(pose[:2], dtype=float)
        if self._last_xy is not None:
            self.distance_m += float(np.hypot(*(xy - self._last_xy)))
        self._last_xy = xy

    def _watch_falls(self) -> None:
        """Count falls in the sim: powered, standing height reached, then the body is down or tipped."""
        if self.record.falls is None or not self.powered:
            return
        up = getattr(self.gait, "height_m", 1.0) >= 0.9 * getattr(self.gait.params, "body_height_m", 0.0)
        rpy = self.robot.body_rpy()
        fallen = up and (self.robot.body_height() < FALL_HEIGHT_M or max(abs(rpy[0]), abs(rpy[1])) > FALL_TILT_RAD)
        if fallen and not self._fallen:
            self.record.falls += 1
        self._fallen = fallen

    def _body_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Body position (3,) and quaternion wxyz (4,): sim ground truth, else the latest SLAM pose."""
        if hasattr(self.robot, "true_pose_3d"):
            return self.robot.true_pose_3d()
        latest = self.slam.latest
        x, y, yaw = latest.pose if latest is not None else se2.compose(self.spawn, np.asarray(self.odom.pose[-1]))
        h = getattr(self.gait, "height_m", 0.1)
        return np.array([x, y, h]), np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _scan_points(scan: Any) -> np.ndarray:
    """Valid returns of a scan as points (N, 2) [m] in the sensor frame."""
    ok = np.isfinite(scan.ranges)
    r, a = scan.ranges[ok], scan.angles[ok]
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
