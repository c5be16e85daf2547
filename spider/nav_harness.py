"""A small closed loop for navigation runs in the sim: SimRobot + gait + SLAM + command stack + navigator.

What the loop (spider/loop.py, spider/session.py) does, cut down to what navigation needs, so the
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

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import numpy as np
from scipy import ndimage

from gait.commands import ServoPower
from gait.engine import GaitEngine
from gait.params import gait_params_from
from nav.coverage import mapped_free_share
import se2
from slam import SlamConfig, SlamEngine
from spider.command_source import CommandStack
from spider.navigation import NavConfig, Navigator
from spider.slam_runner import InStepSlam
from spider.stream import ScanEvent, Snapshot, StateStream, Truth

DT = 0.02


@dataclass
class NavRecord:
    t: list = field(default_factory=list)
    truth: list = field(default_factory=list)  # (3,) every tick
    estimate: list = field(default_factory=list)
    coverage: list = field(default_factory=list)  # (t, share) at every map refresh
    collisions: int = 0  # contact episodes (a new robot-world contact pair)
    collision_pairs: set = field(default_factory=set)
    min_clearance_m: float = math.inf
    sources: list = field(default_factory=list)
    wall_s: float = 0.0


class NavHarness:
    """One sim run with a navigator; see the module docstring. ``world``: name, YAML path or a World."""

    def __init__(self, world: Any = "office", seed: int = 0, static_map: bool = True, threaded: bool = False,
                 nav_cfg: NavConfig | None = None, persons: Iterable[Any] = (), sources: Iterable[Any] = (),
                 map_period_s: float = 2.0, rule: str | None = None) -> None:
        from spider_sim.robot import SimRobot

        self.robot = SimRobot(world=world, seed=seed, lidar=True)
        self.world = self.robot.world
        desc = self.robot.description
        params = gait_params_from(desc.gait_defaults, desc.stance_foot_radius_m, desc.stance_body_height_m, desc.foot_radius_m)
        self.gait = GaitEngine(desc.geometry(), params)
        self.spawn = np.asarray(self.world.spawn, dtype=float)
        self.slam = InStepSlam(SlamEngine(SlamConfig.for_lidar_360(), initial_pose=self.spawn))
        cfg = nav_cfg or NavConfig.for_robot(desc)
        if rule is not None:
            from dataclasses import replace

            cfg.explorer = replace(cfg.explorer, rule=rule)
        self.nav = Navigator(cfg, params.max_speed_mps, params.max_yaw_rate_rad_s,
                             static_map=self.world.grid if static_map else None, threaded=threaded)
        self.stream = StateStream()
        self.nav.attach(self.stream)
        self.stack = CommandStack(sources, persons, self.nav)
        self.map_period_s = map_period_s
        self.record = NavRecord()
        self.events: list[tuple[float, Callable[["NavHarness"], None]]] = []
        g = self.world.grid
        self._wall_dist = ndimage.distance_transform_edt(~g.occupied()) * g.resolution - 0.5 * g.resolution  # [m] to a wall's edge
        self._foot_r = float(desc.foot_radius_m)
        self._body_half = np.asarray(desc.body_size_m[:2], dtype=float) / 2
        self.t0 = 0.0
        self._tick = 0
        self._scan_seq = self._map_seq = self._slam_seq = 0
        self._latest_scan: ScanEvent | None = None
        self._map = None
        self._next_map = 0.0
        self._odom_prev = self.spawn.copy()
        self._slam_anchor: tuple[np.ndarray, np.ndarray] | None = None  # (slam pose, odom) at the last scan
        self._contacts: set = set()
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
            self.slam.submit(scan, o, cov)
            self._scan_seq += 1
            self._slam_seq += 1
            self._slam_anchor = (np.asarray(self.slam.latest.pose, dtype=float), o)
            ev = ScanEvent(scan=scan, odom=o, odom_cov=cov, truth=truth)
            events.append(ev)
            self._latest_scan = ev
        self._odom_prev = odom
        if now - self.t0 >= self._next_map and self.slam.latest is not None:
            self.slam.request_map(0.05)
            self._map, self._map_seq = self.slam.latest_map, self._map_seq + 1
            self._next_map = now - self.t0 + self.map_period_s
            self.record.coverage.append((now - self.t0, self.coverage()))
        pose = odom if self._slam_anchor is None else se2.compose(self._slam_anchor[0], se2.relative(self._slam_anchor[1], odom))
        truth = np.asarray(robot.true_pose())
        self._evaluate(truth)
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
            map=self._map, map_seq=self._map_seq, nav=None, status={},
            truth=Truth(pose=truth, position=np.zeros(3), quat_wxyz=np.array([1.0, 0, 0, 0]), collisions=rec.collisions),
        )
        self.stream.publish(snap)

    def _evaluate(self, truth: np.ndarray) -> None:
        """Collisions (new robot-world contact pairs) every tick, clearance of feet and body corners every 5th."""
        pairs = set(self.robot.collisions())
        new = pairs - self._contacts
        if new:
            self.record.collisions += len(new)
            self.record.collision_pairs |= new
        self._contacts = pairs
        if self._tick % 5:
            return
        feet = self.robot.foot_sites()[:, :2]
        hx, hy = self._body_half
        corners = se2.transform_points(truth, np.array([[hx, hy], [hx, -hy], [-hx, hy], [-hx, -hy]]))
        pts = np.vstack([feet, corners])
        g = self.world.grid
        rc = g.world_to_cell(pts)
        h, w = g.shape
        ok = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
        d = self._wall_dist[rc[ok, 0], rc[ok, 1]]
        d[: min(8, len(d))] -= self._foot_r
        if len(d):
            self.record.min_clearance_m = min(self.record.min_clearance_m, float(d.min()))

    # ---- measures --------------------------------------------------------------------------
    def coverage(self) -> float:
        """Share of the world's free area the latest SLAM map knows as free."""
        m, g = self._map, self.world.grid
        if m is None:
            return 0.0
        return mapped_free_share(g.data, g.resolution, g.origin, m.data, m.resolution, m.origin)

    def walked_m(self) -> float:
        tr = np.asarray(self.record.truth)
        return float(np.hypot(*np.diff(tr[:, :2], axis=0).T).sum()) if len(tr) > 1 else 0.0

    def metrics(self) -> dict:
        """What metrics.json gets for navigation (goals, collisions, clearance, exploration coverage)."""
        st = self.nav.status_dict()
        goals = st["goals"]
        cov = self.record.coverage
        out = {
            "goals_reached": sum(1 for g in goals if g["status"] == "succeeded" and g.get("kind") != "explore"),
            "goals_failed": sum(1 for g in goals if g["status"] == "failed" and g.get("kind") != "explore"),
            "goals": [g for g in goals if g.get("kind") != "explore"],
            "collisions": self.record.collisions,
            "collision_pairs": sorted(self.record.collision_pairs),
            "min_clearance_m": self.record.min_clearance_m,
            "walked_m": self.walked_m(),
            "sim_s": self.record.t[-1] if self.record.t else 0.0,
            "wall_s": self.record.wall_s,
            "nav": {k: v for k, v in st.items() if k not in ("plan", "goals", "frontiers", "carrot")},
        }
        if cov:
            out["coverage_final"] = cov[-1][1]
            out["coverage_vs_time"] = [[round(a, 2), round(b, 4)] for a, b in cov]
        return out
