"""A small closed loop for navigation runs in the sim: SimRobot + gait + SLAM + command stack + navigator.

What the loop (spider/runtime/loop.py, spider/session/session.py) does, cut down to what navigation needs, so the
navigator, the tests, ``spider eval`` and scripts/bench_nav.py drive the very same objects:
50 Hz ticks of ``stack.command(t)`` -> gait -> robot; every scan to SLAM (in step, deterministic)
with the gait odometry as its prior; the SLAM map refreshed every ``map_period_s``; one
``Snapshot`` per tick on a ``StateStream`` the navigator watches. Pose estimate = the latest SLAM
pose moved by the odometry since its scan, as the loop publishes it.

Evaluation only (sim truth, never fed back): collisions of the body or legs with walls and boxes
(``SimRobot.collisions``), the minimum clearance of the feet and body corners to the true walls,
the path walked, the share of the world's free area the SLAM map covers (exploration).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import numpy as np

from gait.commands import ServoPower
from gait.engine import GaitEngine
import se2
from slam import SlamConfig, SlamEngine
from spider.runtime.command_source import CommandStack
from spider.runtime.loop import world_cov
from spider.observers.nav_evaluation import NavEvaluation, NavTruth
from spider.navigation.navigator import NavConfig, Navigator
from spider.estimators.slam_runner import InStepSlam
from spider.runtime.stream import ScanEvent, Snapshot, StateStream, Truth

DT = 0.02


@dataclass
class NavRecord(NavTruth):
    """Every tick's truth and estimate, plus NavEvaluation's measures (collisions, clearance, coverage)."""

    t: list = field(default_factory=list)
    truth: list = field(default_factory=list)  # (3,) every tick
    estimate: list = field(default_factory=list)
    sources: list = field(default_factory=list)
    wall_s: float = 0.0


class NavHarness:
    """One sim run with a navigator; see the module docstring. ``world``: name, YAML path or a World."""

    def __init__(self, world: Any = "office", seed: int = 0, static_map: bool = True, threaded: bool = False,
                 nav_cfg: NavConfig | None = None, persons: Iterable[Any] = (), sources: Iterable[Any] = (),
                 map_period_s: float = 2.0, rule: str | None = None, explorer: dict | None = None) -> None:
        from spider_sim.robot import SimRobot

        self.robot = SimRobot(world=world, seed=seed, lidar=True)
        self.world = self.robot.world
        desc = self.robot.description
        params = desc.gait_params()
        self.gait = GaitEngine(desc.geometry(), params)
        self.spawn = np.asarray(self.world.spawn, dtype=float)
        self.slam = InStepSlam(SlamEngine(SlamConfig.for_lidar_360(), initial_pose=self.spawn))
        cfg = nav_cfg or NavConfig.for_robot(desc)
        if rule is not None:
            from dataclasses import replace

            cfg.explorer = replace(cfg.explorer, rule=rule, **(explorer or {}))
        self.nav = Navigator(cfg, params.max_speed_mps, params.max_yaw_rate_rad_s,
                             static_map=self.world.grid if static_map else None, threaded=threaded)
        self.stream = StateStream()
        self.nav.attach(self.stream)
        self.stack = CommandStack(sources, persons, self.nav)
        self.record = NavRecord()
        self.evaluation = NavEvaluation(self.robot, self.world, self.record)
        self.stream.attach(self.evaluation)
        self.map_period_s = map_period_s
        self.events: list[tuple[float, Callable[["NavHarness"], None]]] = []
        self.t0 = 0.0
        self._tick = 0
        self._scan_seq = self._map_seq = self._slam_seq = 0
        self._latest_scan: ScanEvent | None = None
        self._map = None
        self._next_map = 0.0
        self._odom_prev = self.spawn.copy()
        self._slam_anchor: tuple[np.ndarray, np.ndarray] | None = None  # (slam pose, odom) at the last scan
        self.stopped_t: float | None = None

    # ---- one run ---------------------------------------------------------------------------
    def at(self, t: float, action: Callable[["NavHarness"], None]) -> None:
        """Run ``action(harness)`` once at run time ``t`` [s] (place a box, press a key, send a goal)."""
        self.events.append((float(t), action))
        self.events.sort(key=lambda e: e[0])

    def run(self, duration_s: float, until: Callable[["NavHarness"], bool] | None = None) -> NavRecord:
        """Tick for up to ``duration_s`` of sim time or until ``until(harness)``; returns the record."""
        wall0 = time.perf_counter()
        robot = self.robot
        if self._tick == 0:
            self.t0 = robot.now()
        n = int(round(duration_s / DT))
        try:
            for _ in range(n):
                self._step()
                if until is not None and until(self):
                    break
        finally:
            self.record.wall_s += time.perf_counter() - wall0
        return self.record

    def close(self) -> None:
        self.nav.close()
        self.stream.close()
        self.robot.close()

    def _step(self) -> None:
        robot, gait = self.robot, self.gait
        t = robot.now() - self.t0
        while self.events and self.events[0][0] <= t:
            _, action = self.events.pop(0)
            action(self)
        c = self.stack.command(t)
        self.stack.pop_events()
        if self._tick == 0:
            c = ServoPower(True)
        q = gait.step(c, DT)
        robot.command_joints(q)
        if isinstance(c, ServoPower):
            robot.set_servo_power(c.on)
        self._tick += 1
        robot.sleep_until(self.t0 + self._tick * DT)
        now = robot.now()
        odom = se2.compose(self.spawn, gait.odometry()[0])
        _, cov = gait.odometry()
        events = []
        for scan in robot.scans():
            s = (scan.stamp - (now - DT)) / DT
            o = se2.compose(self._odom_prev, se2.relative(self._odom_prev, odom) * float(np.clip(s, 0.0, 1.0)))
            truth = np.asarray(robot.true_pose())
            ev = ScanEvent(scan=scan, odom=o, odom_cov=world_cov(float(self.spawn[2]), cov), truth=truth)
            self.slam.submit(ev)
            self._scan_seq += 1
            self._slam_seq += 1
            self._slam_anchor = (np.asarray(self.slam.latest.pose, dtype=float), o)
            events.append(ev)
            self._latest_scan = ev
        self._odom_prev = odom
        if now - self.t0 >= self._next_map and self.slam.latest is not None:
            self.slam.request_map(0.05)
            self._map, self._map_seq = self.slam.latest_map, self._map_seq + 1
            self._next_map = now - self.t0 + self.map_period_s
        pose = odom if self._slam_anchor is None else se2.compose(self._slam_anchor[0], se2.relative(self._slam_anchor[1], odom))
        truth = np.asarray(robot.true_pose())
        rec = self.record
        rec.t.append(now - self.t0)
        rec.truth.append(truth)
        rec.estimate.append(pose)
        rec.sources.append(self.stack.source_name)
        snap = Snapshot(
            t=now - self.t0, tick=self._tick, command=c, source=self.stack.source_name, q=q, phases=gait.phases.copy(),
            powered=robot.servo_power, pose=pose, odom=odom, scans=tuple(events), latest_scan=self._latest_scan,
            scan_seq=self._scan_seq, slam_pose=None if self.slam.latest is None else self._slam_anchor[0],
            slam_stamp=None if self.slam.latest is None else float(self.slam.latest.stamp), slam_seq=self._slam_seq,
            map=self._map, map_seq=self._map_seq, nav=self.nav.status_dict(), status={},
            truth=Truth(pose=truth, position=np.zeros(3), quat_wxyz=np.array([1.0, 0, 0, 0]), collisions=rec.collisions),
            # (position/quat: the harness has no viewer that needs them)
        )
        self.stream.publish(snap)

    # ---- measures --------------------------------------------------------------------------
    def coverage(self) -> float:
        """Share of the world's free area the latest SLAM map knows as free."""
        return self.evaluation.coverage(self._map)

    def walked_m(self) -> float:
        tr = np.asarray(self.record.truth)
        return float(np.hypot(*np.diff(tr[:, :2], axis=0).T).sum()) if len(tr) > 1 else 0.0

    def metrics(self) -> dict:
        """What metrics.json gets for navigation (goals, collisions, clearance, exploration coverage)."""
        st = self.nav.status_dict()
        goals = st["goals"]
        out = {
            "goals_reached": sum(1 for g in goals if g["status"] == "succeeded" and g.get("kind") != "explore"),
            "goals_failed": sum(1 for g in goals if g["status"] == "failed" and g.get("kind") != "explore"),
            "goals": [g for g in goals if g.get("kind") != "explore"],
            **self.evaluation.metrics(),
            "walked_m": self.walked_m(),
            "sim_s": self.record.t[-1] if self.record.t else 0.0,
            "wall_s": self.record.wall_s,
            "nav": {k: v for k, v in st.items() if k not in ("plan", "goals", "frontiers", "carrot")},
        }
        return out
