"""A small wall-clock loop that publishes Snapshots, until ``spider.session`` (issue 10) lands.

TEMPORARY. ``spider.session.build`` is the real thing (the loop helper is building it); this is
the same contract in miniature so the station can be built and tested now: robot -> CommandStack
(the panel as the person) -> gait -> robot, scans -> threaded SLAM, one ``Snapshot`` per tick on
``self.stream``, loop events (mapping, lidar mode) acted on, the usual outputs written at the end.
Once session.py is on main, `spider station` builds on it and this file goes.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from gait.engine import GaitEngine
from gait.params import gait_params_from
from slam import SlamConfig, SlamEngine
import se2
from spider.command_source import CommandStack
from spider.errors import ConfigError
from spider.loop import PoseHistory, world_cov
from spider.outputs import MAP_RESOLUTION_M, write_outputs
from spider.slam_runner import ThreadedSlam
from spider.stream import ScanEvent, Snapshot, StateStream, Truth
from spider.vocabulary import LidarMode, ServoPower, SetMapping, Stop


def warm_up_slam() -> None:
    """Compile (or load from numba's cache) the scan matcher before the loop starts: a first compile
    takes tens of seconds, and a real-time loop must not spend them with scans piling up."""
    from spider.hal import LidarScan

    a = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    r = 2.0 / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a)))  # a 4 m square room
    engine = SlamEngine(SlamConfig.for_lidar_360(), initial_pose=np.zeros(3))
    for k in range(3):
        engine.add_scan(LidarScan(0.2 * k, a, r, np.zeros(360), np.full(360, 40, np.uint8)), odom_pose=np.zeros(3), odom_cov=np.eye(3) * 1e-4)
    engine.occupancy_map(MAP_RESOLUTION_M)
    engine.debug()


class StandinSession:
    """Robot + gait + stack + threaded SLAM + stream, ticking at ``rate_hz`` on the wall clock."""

    def __init__(self, robot: Any, spawn: np.ndarray, *, persons=(), out_dir: Path | None = None, world: Any = None,
                 rate_hz: float = 50.0, map_period_s: float = 0.5) -> None:
        self.robot, self.spawn, self.out_dir, self.world = robot, np.asarray(spawn, float), out_dir, world
        desc = robot.description
        params = gait_params_from(desc.gait_defaults, desc.stance_foot_radius_m, desc.stance_body_height_m, desc.foot_radius_m)
        self.gait = GaitEngine(desc.geometry(), params)
        self.stack = CommandStack(persons=persons)
        self.estimator = ThreadedSlam(SlamEngine(SlamConfig.for_lidar_360(), initial_pose=self.spawn))
        self.stream = StateStream()
        self.rate_hz, self.map_period_s = rate_hz, map_period_s
        self.mapping = True
        self.lidar_mode_error = ""
        self.stop_requested = threading.Event()
        self.ticks = self.overruns = self.scan_seq = 0
        self.falls = 0 if hasattr(robot, "body_height") else None
        self._odom, self._truth = PoseHistory(), PoseHistory()
        self.scan_stamps: list[float] = []
        self.odom_at_scan: list[np.ndarray] = []
        self.truth_at_scan: list[np.ndarray] = []
        self.wall_s = 0.0

    def run(self) -> None:
        """Tick until ``stop_requested`` or Ctrl-C (KeyboardInterrupt ends it cleanly)."""
        robot, gait, dt = self.robot, self.gait, 1.0 / self.rate_hz
        t0, wall0 = robot.now(), time.perf_counter()
        powered, latest, k = False, None, 0
        slam_seq = map_seq = debug_seq = 0
        last_map = last_debug = -1e9
        last_slam = last_map_obj = last_debug_obj = None
        sim = hasattr(robot, "true_pose")
        try:
            while not self.stop_requested.is_set() and not self.stack.done:
                t = robot.now()
                command = self.stack.command(t - t0)
                if k == 0:
                    command = ServoPower(True)
                for e in self.stack.pop_events():
                    self._event(e)
                q = gait.step(command, dt)
                robot.command_joints(q)
                if isinstance(command, ServoPower) and command.on != powered:
                    robot.set_servo_power(command.on)
                    powered = command.on
                k += 1
                tick_t = t0 + k * dt
                robot.sleep_until(tick_t) if sim else None
                lag = wall0 + k * dt - time.perf_counter()
                if lag > 0:
                    time.sleep(lag)
                elif lag < -dt:
                    self.overruns += 1
                if not sim:
                    robot.sleep_until(max(tick_t, robot.now()))
                now = robot.now()
                self._odom.add(now, gait.odometry()[0])
                truth = robot.true_pose() if sim else None
                if sim:
                    self._truth.add(now, np.asarray(truth))
                events = self._scans(gait)
                if events:
                    latest = events[-1]
                res = self.estimator.latest
                if res is not None and res is not last_slam:
                    last_slam, slam_seq = res, slam_seq + 1
                if wall0 + k * dt - last_map > self.map_period_s:
                    last_map = wall0 + k * dt
                    self.estimator.request_map(MAP_RESOLUTION_M)
                    dbg = self.estimator.debug()
                    if dbg is not last_debug_obj and dbg:
                        last_debug_obj, debug_seq = dbg, debug_seq + 1
                if self.estimator.latest_map is not last_map_obj:
                    last_map_obj, map_seq = self.estimator.latest_map, map_seq + 1
                odom = se2.compose(self.spawn, self._odom.pose[-1])
                pose = odom if res is None else se2.compose(res.pose, se2.relative(self._odom.at(res.stamp), self._odom.pose[-1]))
                if sim and k % 5 == 0:
                    self._watch_fall(powered)
                self.ticks += 1
                self.stream.publish(Snapshot(
                    t=now, tick=k, command=command, source=self.stack.source_name, q=q, phases=gait.phases.copy(),
                    powered=powered, pose=np.asarray(pose, float), odom=odom, scans=tuple(events), latest_scan=latest,
                    scan_seq=self.scan_seq, slam_pose=None if res is None else np.asarray(res.pose, float),
                    slam_stamp=None if res is None else float(res.stamp), slam_seq=slam_seq, map=last_map_obj, map_seq=map_seq,
                    debug=last_debug_obj, debug_seq=debug_seq, mapping=self.mapping, status=self._status(),
                    truth=self._truth_now(robot) if sim else None))
        except KeyboardInterrupt:
            pass
        finally:
            self.wall_s = time.perf_counter() - wall0
            robot.command_joints(gait.step(Stop(), dt))

    def _scans(self, gait: GaitEngine) -> list[ScanEvent]:
        out = []
        scans = self.robot.scans()
        if not scans:
            return out
        cov = world_cov(float(self.spawn[2]), gait.odometry()[1])
        for scan in scans:
            odom = se2.compose(self.spawn, self._odom.at(scan.stamp))
            truth = self._truth.at(scan.stamp) if self._truth.t else None
            self.scan_seq += 1
            self.scan_stamps.append(float(scan.stamp))
            self.odom_at_scan.append(odom)
            if truth is not None:
                self.truth_at_scan.append(truth)
            if self.mapping:
                self.estimator.submit(scan, odom, cov)
            out.append(ScanEvent(scan, odom, cov, truth))
        return out

    def _event(self, e: Any) -> None:
        if isinstance(e, SetMapping):
            self.mapping = bool(e.on)
        elif isinstance(e, LidarMode):
            if not hasattr(self.robot, "set_lidar_mode"):
                self.lidar_mode_error = "this backend has no lidar mode control"
                return
            try:
                self.robot.set_lidar_mode(e.rate_hz, e.sector)
                self.lidar_mode_error = ""
            except ConfigError as exc:  # refused by the backend (rate out of range, fixed on an A1): shown, loop goes on
                self.lidar_mode_error = str(exc)

    def _watch_fall(self, powered: bool) -> None:
        up = self.gait.height_m >= 0.9 * self.gait.params.body_height_m
        rpy = self.robot.body_rpy()
        fallen = powered and up and (self.robot.body_height() < 0.06 or max(abs(rpy[0]), abs(rpy[1])) > np.deg2rad(30))
        if fallen and not getattr(self, "_fallen", False):
            self.falls += 1
        self._fallen = fallen

    def _truth_now(self, robot: Any) -> Truth:
        pos, quat = robot.true_pose_3d()
        return Truth(pose=np.asarray(robot.true_pose()), position=pos, quat_wxyz=quat, fallen=getattr(self, "_fallen", False))

    def _status(self) -> dict:
        s = {"overruns": self.overruns, "rate_hz": self.rate_hz, "scans": self.scan_seq, "dropped_scans": self.estimator.dropped,
             "loop_closures": self.estimator.loop_closures, "falls": self.falls, "pace": "wall"}
        if hasattr(self.robot, "lidar_mode"):
            s["lidar_mode"] = self.robot.lidar_mode()
        if self.lidar_mode_error:
            s["refused"] = self.lidar_mode_error
        if hasattr(self.robot, "status"):
            s["backend"] = self.robot.status()
        return s

    def write(self) -> dict:
        """The usual run outputs into ``out_dir``: map, trajectories, metrics."""
        self.estimator.finish()
        stamps, poses = self.estimator.engine.trajectory()
        slam_map = self.estimator.engine.occupancy_map(MAP_RESOLUTION_M) if len(stamps) else None
        truth = np.asarray(self.truth_at_scan).reshape(-1, 3) if self.truth_at_scan else None
        return write_outputs(
            self.out_dir, slam_stamps=stamps, slam_poses=poses, slam_map=slam_map, scan_stamps=np.asarray(self.scan_stamps),
            odom_poses=np.asarray(self.odom_at_scan).reshape(-1, 3), truth_poses=truth,
            truth_map=getattr(self.world, "grid", None), run_metrics={
                "wall_s": round(self.wall_s, 3), "ticks": self.ticks, "tick_overruns": self.overruns, "scans": self.scan_seq,
                "scans_mapped": len(stamps), "dropped_scans": self.estimator.dropped, "loop_closures": self.estimator.loop_closures,
                "falls": self.falls}, config={"command": "station", "stand_in_loop": True})
