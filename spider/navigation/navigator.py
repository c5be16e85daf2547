"""The navigator: nav/ behind the loop's ``Navigator`` protocol (spider/runtime/command_source.py).

It watches the state stream in two ways:

- inline (``publish``, inside the tick, cheap): the latest pose and scan; the scan's points are
  what the obstacle stop checks every tick in the direction the controller wants to walk;
- beside the loop (``threaded=True``: its own thread fed by a latest-wins Subscription): costmap
  updates (static map + obstacle layer from the scans), planning, frontier selection. The
  controller runs every tick in ``command(t)`` on the latest plan, so the loop never waits on
  planning. Headless sim runs may run that work in step instead (``threaded=False``): the same
  code, deterministic for a seed (DESIGN.md).

States: idle -> planning -> following (-> blocked -> recovering) -> succeeded | failed | canceled.
Exploration runs goals chosen by the explorer, then one goal back to the start. ``status_dict()`` is
what goes into ``Snapshot.nav`` and metrics.json.

Goals on a map still being made (the live SLAM map, as Nav2 with slam_toolbox): the planner may
cross unknown space (Nav2's ``allow_unknown: true``, at a higher cost, keeping off known walls) and
replans as the map grows; a goal beyond the map's current extent (by at most
``goal_max_outside_m``) grows the planning grid with unknown cells around it. On a saved map
(``static_map``) unknown space stays a wall, as the map will not learn more. A goal always ends:

- ``outside_map`` at once (beyond a saved map, or farther than ``goal_max_outside_m`` beyond the live one);
- on a saved map, any reason the first plan fails with (``goal_in_obstacle``, ``unreachable``, ...) at once;
- on the live map, ``fail_after_plans`` failed plans in a row (about that many replan periods): the map
  showed the goal inside an obstacle or walled off (``goal_in_obstacle``, ``unreachable``);
- ``no_progress`` when the robot came no nearer the goal (by ``progress_m``) and moved no farther than
  ``progress_moved_m`` for ``no_progress_timeout_s``, whatever the state (Nav2's progress checker);
- ``stuck`` when the recovery behaviours are used up; ``canceled`` by a person, a new goal or a command
  line that takes over.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nav.controller import ControllerConfig, GoalChecker, GoalCheckerConfig, PurePursuit
from nav.costmap import Costmap, CostmapConfig
from nav.explorer import Explorer, ExplorerConfig
from nav.obstacles import ObstacleConfig, free_distance, raytrace_scan, stoppable_speed, stopping_distance
from nav.planner import Plan, PlannerConfig, plan
from nav.recovery import Behaviour, Recovery, RecoveryConfig
import se2
from slam.preprocess import scan_to_points  # the one scan -> points (range gate; the lidar sits on the body axis)
from spider.runtime.vocabulary import CancelGoal, Explore, GaitCommand, Goal, LoopCommand, Stop, Walk
from spider.robot.footprint import footprint_radius_m

IMMEDIATE_REASONS = ("outside_map", "start_outside_map", "no_map")  # plan failures that end a goal at once


@dataclass
class NavConfig:
    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    goal_checker: GoalCheckerConfig = field(default_factory=GoalCheckerConfig)
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    explorer: ExplorerConfig = field(default_factory=ExplorerConfig)
    replan_period_s: float = 2.0  # replan on the latest costmap this often while following [s]
    blocked_timeout_s: float = 3.0  # blocked this long after a replan: a recovery behaviour [s]
    stuck_timeout_s: float = 20.0  # no progress along the plan this long: a recovery behaviour [s]
    explore_goal_tolerance_m: float = 0.6  # exploration goals need only be approached (it sees from there)
    explore_allow_unknown: bool = True  # exploration goals may be planned through unknown space (NavFn's allow_unknown)
    explore_blocked_reach_m: float = 0.8  # stopped by an obstacle this near an exploration goal: reached (it sees from there)
    explore_time_limit_s: float = math.inf
    min_creep_mps: float = 0.02  # slower than this because of an obstacle ahead counts as blocked
    explore_min_s: float = 5.0  # "nothing left to explore" is believed only after this long (the first maps are thin)
    goal_allow_unknown: bool = True  # goals on the live map may be planned through unknown space (Nav2's default)
    goal_max_outside_m: float = 30.0  # a goal up to this far beyond the live map's extent grows the planning grid [m]
    goal_frame_margin_m: float = 2.0  # unknown cells kept around such a goal to plan around it [m]
    fail_after_plans: int = 5  # failed plans in a row that end a goal (live map; a saved map: the first)
    no_progress_timeout_s: float = 45.0  # no progress this long ends a goal (no_progress) [s]
    progress_m: float = 0.25  # nearer the goal by this counts as progress [m]
    progress_moved_m: float = 1.0  # this far from where the last progress was counts as progress (a detour) [m]

    @classmethod
    def for_robot(cls, desc: Any, margin_m: float = 0.03, **kw: Any) -> "NavConfig":
        """Radii from the robot description: footprint radius + a safety margin everywhere."""
        r = footprint_radius_m(desc) + margin_m
        cfg = cls(**kw)
        cfg.costmap = CostmapConfig(**{**cfg.costmap.__dict__, "robot_radius_m": r, "inflation_radius_m": max(cfg.costmap.inflation_radius_m, r + 0.3)})
        cfg.controller = ControllerConfig(**{**cfg.controller.__dict__, "robot_radius_m": r})
        cfg.obstacles = ObstacleConfig(**{**cfg.obstacles.__dict__, "robot_radius_m": r})
        return cfg


@dataclass(frozen=True)
class PlanOut:
    """What the planning side hands the control side (immutable: swapped whole)."""

    seq: int
    goal_seq: int
    path: np.ndarray
    clearance: np.ndarray
    goal_xy: np.ndarray
    goal_yaw: float | None
    stamp: float


class Navigator:
    """Goal and exploration behaviour as a command source for the loop (see the module docstring)."""

    def __init__(self, cfg: NavConfig | None = None, max_speed_mps: float = 0.27, max_yaw_rate_rad_s: float = 1.0,
                 static_map: Any = None, threaded: bool = True, name: str = "navigator") -> None:
        self.cfg = cfg or NavConfig()
        self.name = name
        self.threaded = threaded
        self.static_map = static_map  # a slam.GridMap to plan on (a saved map); None: the loop's SLAM map
        self.costmap = Costmap(self.cfg.costmap)
        self.controller = PurePursuit(self.cfg.controller, max_speed_mps, max_yaw_rate_rad_s)
        self.checker = GoalChecker(self.cfg.goal_checker)
        self.recovery = Recovery(self.cfg.recovery)
        self.explorer = Explorer(self.cfg.explorer)
        self._lock = threading.Lock()
        self._wake = threading.Event()
        # shared state (loop <-> worker), under _lock
        self.state = "idle"
        self.reason = ""
        self.goal: Goal | None = None
        self.exploring = False
        self.returning = False
        self._goal_seq = 0
        self._plan: PlanOut | None = None
        self._replan = False
        self._fail: str | None = None
        self._explore_target: np.ndarray | None = None
        self._explore_done = False
        self.exploration: dict | None = None  # why and when the exploration ended (metrics.json); None: none started
        # loop-side state
        self.pose: np.ndarray | None = None
        self.t = 0.0
        self._scan_pts = np.zeros((0, 2))
        self._scan_pose: np.ndarray | None = None
        self._behaviour: tuple[Behaviour, float] | None = None
        self._blocked_since: float | None = None
        self._progress: tuple[float, float] = (math.inf, 0.0)  # (best remaining m, time)
        self._speed = 0.0
        self._last_twist = np.zeros(3)
        self._plan_used = -1
        self._start_pose: np.ndarray | None = None
        self.goals: list[dict] = []  # one record per goal: metrics
        self.counters = {"plans": 0, "plan_failures": 0, "replans": 0, "stops_for_obstacles": 0, "recoveries": 0, "plan_ms_max": 0.0,
                         "plan_ms_total": 0.0, "costmap_updates": 0, "blacklisted": 0, "explore_goals": 0, "plans_in_loop_thread": 0}
        self._loop_thread: int | None = None
        self._status_key: tuple | None = None
        self._status: dict = {}
        # worker-side state
        self._map_seq = -1
        self._explore_map_seq = -1
        self._grid: Any = None  # the latest map the costmap was built from
        self._frame: tuple | None = None  # (origin (2,), (rows, cols), resolution) of the planning grid
        self._goal_box: tuple | None = None  # (lo (2,), hi (2,)) [m]: what the planning grid must hold for the goal
        self._boxed_seq = -1
        self._plan_fails = 0
        self._goal_progress: tuple | None = None  # (best distance to the goal [m], time, (x, y) there)
        self.walked_m = 0.0  # distance walked while the navigator watched [m]
        self._walked_prev: tuple | None = None
        self._no_frontier = 0
        self._no_frontier_seq = -1
        self._explore_last_t = -math.inf
        self._explore_t0 = 0.0
        self._last_map: np.ndarray | None = None
        self._scan_seq = -1
        self._last_plan_t = -math.inf
        self._worker_goal_seq = -1
        self._sub = None
        self._thread: threading.Thread | None = None
        self._stop = False
        self._error: BaseException | None = None

    # ---- the Navigator protocol -------------------------------------------------------------
    @property
    def active(self) -> bool:
        """A goal or an exploration is in progress (a finished one leaves the robot to the other sources: Stop)."""
        return self.state not in ("idle", "succeeded", "failed", "canceled")

    @property
    def status(self) -> str:
        g = self.goal
        where = f" -> ({g.x:.2f}, {g.y:.2f})" if g is not None else ""
        return f"nav {self.state}{where}" + (f" ({self.reason})" if self.reason else "")

    def handle(self, command: LoopCommand) -> None:
        """Goal, Explore or CancelGoal (from the command stack)."""
        if isinstance(command, CancelGoal):
            self.cancel("canceled")
            return
        if isinstance(command, Explore):
            with self._lock:
                self.exploring, self.returning, self._explore_done = True, False, False
                self.exploration = {"rule": self.explorer.cfg.rule, "state": "exploring", "t_start": self.t, "ended": None, "t_done": None,
                                    "reason": ""}
                self.explorer.current = None
                self._explore_target = None
                self._no_frontier = 0
                self._explore_map_seq = -1
                self._start_pose = None if self.pose is None else self.pose.copy()
                self._explore_t0 = self.t
                self._new_goal(None)
            return
        if isinstance(command, Goal):
            if not all(math.isfinite(v) for v in (command.x, command.y)) or (command.yaw is not None and not math.isfinite(command.yaw)):
                self.state, self.reason = "failed", "goal_not_finite"
                self.goals.append({"goal": [command.x, command.y, command.yaw], "kind": "goal", "status": "failed", "reason": "goal_not_finite",
                                   "t_start": self.t, "t_end": self.t, "time_s": 0.0, "path_m": 0.0, "plan_m": None})
                return
            with self._lock:
                self.exploring = self.returning = False
                self._new_goal(command)

    def _new_goal(self, goal: Goal | None) -> None:
        """(under _lock) start a goal (None: exploration, the worker picks the goals)."""
        self.goal = goal
        self._goal_seq += 1
        self._plan = None
        self._replan = True
        self._fail = None
        self.state, self.reason = "planning", ""
        self._plan_fails = 0
        self._goal_progress = None
        self.checker.reset()
        self.recovery.reset()
        self._behaviour, self._blocked_since = None, None
        self._progress = (math.inf, self.t)
        if goal is not None:
            self.goals.append({"goal": [goal.x, goal.y, goal.yaw], "kind": "return" if self.returning else ("explore" if self.exploring else "goal"),
                               "t_start": self.t, "status": "active", "reason": "", "path_m": 0.0, "plan_m": None,
                               "start": None if self.pose is None else [float(v) for v in self.pose]})
        self._wake.set()

    def command(self, t: float) -> GaitCommand | None:
        """The walk command of this tick while active (the controller on the latest plan)."""
        self.t = t
        self._loop_thread = threading.get_ident()
        self._raise_worker_error()
        if not self.active:
            return None
        if self.goal is not None and self.pose is not None and not (self.exploring and not self.returning):
            self._watch_progress(t)
        with self._lock:
            fail, p = self._fail, self._plan
        if fail is not None:
            if self.exploring and not self.returning:  # an exploration goal given up (stuck): blacklisted, the explorer goes on
                with self._lock:
                    if self.goal is not None:
                        self.explorer.goal_failed(np.array([self.goal.x, self.goal.y]))
                        self.counters["blacklisted"] += 1
                    self._record_goal("failed", fail)
                    self._fail, self._plan, self.goal, self._replan = None, None, None, True
                    self.state = "planning"
                self._behaviour, self._blocked_since = None, None
                self._wake.set()
                return Walk(0.0, 0.0, 0.0)
            self._finish_goal("failed", fail)
            return Stop()
        if self.pose is None:
            return Stop()
        if self._behaviour is not None:  # recovery behaviour in progress
            b, t_end = self._behaviour
            if t < t_end:
                return Walk(*b.twist)
            self._behaviour = None
            self._request_replan()
        if p is None or self.goal is None:
            if self.state == "blocked":  # the way was lost (an obstacle closed it): wait for a replan, then recover
                return self._blocked(t, self._last_twist)
            return Walk(0.0, 0.0, 0.0) if self.exploring else Stop()  # between exploration goals: keep stepping
        if p.seq != self._plan_used:
            self._plan_used = p.seq
            hold = float(self.pose[2])
            self.controller.set_path(p.path, p.clearance, hold_yaw=hold)
            self.state = "following"
        goal_yaw = p.goal_yaw
        if self.exploring and not self.returning:  # an exploration goal need only be approached
            if math.hypot(p.goal_xy[0] - self.pose[0], p.goal_xy[1] - self.pose[1]) <= self.cfg.explore_goal_tolerance_m:
                self._goal_reached()
                return Walk(0.0, 0.0, 0.0)
        if self.checker.check(self.pose, p.goal_xy, goal_yaw):
            self._goal_reached()
            return Stop()
        twist = self.controller.compute(self.pose, goal_yaw, self._speed, xy_reached=self.checker.xy_reached)
        # obstacle stop: the footprint's free distance in the direction of travel, from the latest scan
        if math.hypot(twist[0], twist[1]) > 1e-4:
            free = free_distance(self._points_now(), twist[:2], self.cfg.obstacles.robot_radius_m)
            need = stopping_distance(max(self._speed, math.hypot(twist[0], twist[1])), self.cfg.obstacles)
            if free < need:
                return self._blocked(t, twist)
            # not faster than what stops within the free distance
            v, cap = math.hypot(twist[0], twist[1]), stoppable_speed(free, self.cfg.obstacles)
            if v > cap:
                if cap < self.cfg.min_creep_mps:  # would only creep: as good as blocked (recovers after a while)
                    return self._blocked(t, twist)
                twist = np.array([twist[0] * cap / v, twist[1] * cap / v, twist[2]])
        self._blocked_since = None
        self._check_progress(t)
        self._last_twist = twist
        self._speed = math.hypot(twist[0], twist[1])
        return Walk(float(twist[0]), float(twist[1]), float(twist[2]))

    # ---- control-side helpers ---------------------------------------------------------------
    def _points_now(self) -> np.ndarray:
        """The latest scan's points in the current body frame (moved by the pose change since the scan)."""
        if self._scan_pose is None or not len(self._scan_pts):
            return self._scan_pts
        rel = se2.relative(self.pose, self._scan_pose)
        return se2.transform_points(rel, self._scan_pts)

    def _blocked(self, t: float, twist: np.ndarray) -> GaitCommand:
        p = self._plan
        if (self.exploring and not self.returning and p is not None and self.pose is not None
                and math.hypot(p.goal_xy[0] - self.pose[0], p.goal_xy[1] - self.pose[1]) <= self.cfg.explore_blocked_reach_m):
            self._goal_reached()  # an exploration goal only has to be looked from: close enough, on to the next
            return Walk(0.0, 0.0, 0.0)
        if self._blocked_since is None:
            self._blocked_since = t
            self.counters["stops_for_obstacles"] += 1
            self.state = "blocked"
            self._request_replan()
        elif t - self._blocked_since > self.cfg.blocked_timeout_s:
            self._blocked_since = None
            self._start_recovery(t, "blocked", back=(-twist[0], -twist[1]))
        self._speed = 0.0
        return Walk(0.0, 0.0, 0.0)

    def _watch_progress(self, t: float) -> None:
        """End a goal (``no_progress``) that came no nearer and made no detour for ``no_progress_timeout_s``."""
        g, cfg = self.goal, self.cfg
        xy = self.pose[:2]
        d = math.hypot(g.x - xy[0], g.y - xy[1])
        gp = self._goal_progress
        if gp is None or d < gp[0] - cfg.progress_m or math.hypot(*(xy - gp[2])) > cfg.progress_moved_m:
            self._goal_progress = (d if gp is None else min(d, gp[0]), t, xy.copy())
        elif t - gp[1] > cfg.no_progress_timeout_s:
            with self._lock:
                if self._fail is None:
                    self._fail = (f"no_progress: no nearer than {gp[0]:.2f} m and no detour for {cfg.no_progress_timeout_s:g} s"
                                  + (f" (last plan: {self.reason})" if self.reason else ""))

    def _check_progress(self, t: float) -> None:
        rem = self.controller.remaining_m
        best, since = self._progress
        if rem < best - 0.1:
            self._progress = (rem, t)
            self.recovery.reset()
        elif t - since > self.cfg.stuck_timeout_s:
            self._progress = (best, t)
            self._start_recovery(t, "no_progress")

    def _start_recovery(self, t: float, why: str, back: tuple[float, float] = (-1.0, 0.0)) -> None:
        b = self.recovery.next(back_direction=back)
        if b is None:
            with self._lock:
                self._fail = f"stuck: {why} after {len(self.recovery.history)} recovery behaviours"
            return
        self.counters["recoveries"] += 1
        self.state = f"recovering:{b.name}"
        if b.name == "replan":
            self._request_replan()
        else:
            self._behaviour = (b, t + b.duration_s)

    def _request_replan(self) -> None:
        with self._lock:
            self._replan = True
        self.counters["replans"] += 1
        self._wake.set()

    def _goal_reached(self) -> None:
        if self.exploring and not self.returning:
            with self._lock:  # the explorer's goal is reached: the worker picks the next
                if self.goal is not None:
                    self.explorer.goal_reached((self.goal.x, self.goal.y), self._map_seq)
                self._record_goal("succeeded", "")
                self._plan, self.goal, self._replan = None, None, True
                self.state = "planning"
            self._wake.set()
            return
        self._finish_goal("succeeded", "")

    def _record_goal(self, status: str, reason: str) -> None:
        if self.goals and self.goals[-1]["status"] == "active":
            g = self.goals[-1]
            g.update(status=status, reason=reason, t_end=self.t, time_s=self.t - g["t_start"],
                     end=None if self.pose is None else [float(v) for v in self.pose])

    def _finish_goal(self, status: str, reason: str) -> None:
        with self._lock:
            ex = self.exploration
            if ex is not None and ex["state"] in ("exploring", "returning") and (self.exploring or self.returning):
                if self.returning:  # the way home ended: the exploration is over
                    ex.update(state="home" if status == "succeeded" else f"return_{status}", t_end=self.t,
                              **({} if status == "succeeded" else {"return_reason": reason}))
                else:  # canceled (a person, a new goal) or failed before the explorer said it was done
                    ex.update(state=status, ended=status, t_end=self.t, reason=reason)
            self._record_goal(status, reason)
            self.exploring = self.returning = False
            self._plan, self._fail = None, None
            self.state, self.reason = status, reason
        self._speed = 0.0

    def _end(self, status: str, reason: str) -> None:
        if not self.active:
            return
        self._finish_goal(status, reason)

    def cancel(self, reason: str = "canceled") -> None:
        """Drop the goal or exploration (the robot stands); ``reason`` goes into its record."""
        self._end("canceled", reason)

    # ---- the stream ---------------------------------------------------------------------------
    def attach(self, stream: Any) -> "Navigator":
        """Watch the loop's state stream: inline for the pose and scans, a subscription for the worker."""
        stream.attach(self)
        if self.threaded:
            self._sub = stream.subscribe(maxlen=1)
            self._thread = threading.Thread(target=self._work, name="navigator", daemon=True)
            self._thread.start()
        return self

    def publish(self, snap: Any) -> None:
        """Inline observer (inside the tick): pose, the latest scan's points, path length walked."""
        pose = np.asarray(snap.pose, dtype=float)
        step = self._walked_step(snap)
        self.walked_m += step
        if self.goals and self.goals[-1]["status"] == "active":
            self.goals[-1]["path_m"] += step
            if self.goals[-1].get("start", 0) is None:  # a goal given before the first pose
                self.goals[-1]["start"] = [float(v) for v in pose]
        self.pose = pose
        self.t = float(snap.t)
        if self.exploring:
            self.explorer.note_pose(pose)
        ev = snap.latest_scan
        if ev is not None and snap.scan_seq != getattr(self, "_inline_scan_seq", -1):
            self._inline_scan_seq = snap.scan_seq
            s = ev.scan
            self._scan_pts = scan_to_points(s.angles, s.ranges, min_range_m=self.cfg.obstacles.min_range_m, max_range_m=4.0)
            self._scan_pose = pose.copy()
        if not self.threaded and self.active:
            self.step(snap)

    def _walked_step(self, snap: Any) -> float:
        """Distance walked since the last snapshot [m]: the loop's own measure (``status['distance_m']``: the
        sim's truth, the robot's pose at its scans) when it publishes one, else the gait odometry's. Not the
        pose estimate's steps, which add up every SLAM correction of a robot standing still (only a caller
        that gives neither gets those)."""
        st = snap.status if isinstance(getattr(snap, "status", None), dict) else {}
        odom = getattr(snap, "odom", None)
        if "distance_m" in st:
            key, value = "loop", float(st["distance_m"])
        else:
            key, value = ("odom", np.asarray(odom, dtype=float)[:2]) if odom is not None else ("pose", np.asarray(snap.pose, dtype=float)[:2])
        prev, self._walked_prev = self._walked_prev, (key, value)
        if prev is None or prev[0] != key:
            return 0.0
        return max(value - prev[1], 0.0) if key == "loop" else float(math.hypot(*(value - prev[1])))

    def close(self) -> None:
        self._stop = True
        self._wake.set()
        if self._sub is not None:
            self._sub.close()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def _work(self) -> None:
        try:
            while not self._stop:
                snap = self._sub.get(timeout=0.2)
                if snap is None:
                    continue
                if self.active:
                    self.step(snap)
        except BaseException as exc:  # surfaced in the loop's thread by command()
            self._error = exc

    def _raise_worker_error(self) -> None:
        if self._error is not None:
            raise RuntimeError(f"navigator worker failed: {self._error!r}") from self._error

    # ---- the planning side (worker thread, or in step) ----------------------------------------
    def step(self, snap: Any) -> None:
        """Costmap update, then plan / choose frontiers when needed. Runs beside the loop (or in step)."""
        self._update_costmap(snap)
        if self.costmap.cost.size == 0:
            return
        with self._lock:
            goal, seq, replan, exploring = self.goal, self._goal_seq, self._replan, self.exploring
        t = float(snap.t)
        pose = np.asarray(snap.pose, dtype=float)
        new_map = self._map_seq != self._explore_map_seq
        idle = goal is None and t - self._explore_last_t >= 0.5  # between goals: look again soon (explore_lite: at once)
        if exploring and not self.returning and (self.explorer.due(t, new_map) or idle):
            self._explore_map_seq, self._explore_last_t = self._map_seq, t  # ours: every new map; explore_lite: its planner_frequency
            self._explore_step(pose, t, seq, goal)
            with self._lock:
                goal, seq, replan = self.goal, self._goal_seq, self._replan
        if goal is None:
            return
        due = replan or seq != self._worker_goal_seq or t - self._last_plan_t >= self.cfg.replan_period_s
        if not due:
            return
        self._plan_to(goal, pose, t, seq)

    def _update_costmap(self, snap: Any) -> None:
        grid = self.static_map if self.static_map is not None else snap.map
        seq = 0 if self.static_map is not None else snap.map_seq
        new_map = grid is not None and seq != self._map_seq
        if new_map:
            self._map_seq, self._grid = seq, grid
        boxed = self._grid is not None and self._want_goal_box(self._grid)
        if new_map or boxed:
            data, origin = self._planning_grid(self._grid)
            self.costmap.update_map(data, self._grid.resolution, origin)
            self._last_map = data
            self.counters["costmap_updates"] += 1
        ev = snap.latest_scan
        if ev is not None and snap.scan_seq != self._scan_seq and self.costmap.cost.size:
            self._scan_seq = snap.scan_seq
            pose = snap.slam_pose if (snap.slam_pose is not None and snap.slam_stamp == ev.scan.stamp) else snap.pose
            mark = raytrace_scan(self.costmap.obstacle, np.asarray(pose, float), ev.scan.angles, ev.scan.ranges, self.costmap.origin,
                                 self.costmap.resolution, self.cfg.obstacles)
            self.costmap.set_obstacles(mark)

    def _map_box(self, grid: Any) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) corners of a map's extent [m]."""
        lo = np.asarray(grid.origin, dtype=float)[:2]
        return lo, lo + np.array([grid.data.shape[1], grid.data.shape[0]]) * grid.resolution

    def _beyond_map_m(self, grid: Any, xy: tuple[float, float]) -> float:
        """How far [m] a point lies outside a map's extent (0 inside)."""
        lo, hi = self._map_box(grid)
        p = np.asarray(xy, dtype=float)
        return float(np.hypot(*np.maximum(np.maximum(lo - p, p - hi), 0.0)))

    def _want_goal_box(self, grid: Any) -> bool:
        """(worker) Make the planning grid hold a new goal on the live map (and room around it); True when it grew."""
        with self._lock:
            goal, seq, exploring = self.goal, self._goal_seq, self.exploring and not self.returning
        if self.static_map is not None or goal is None or exploring or seq == self._boxed_seq:
            return False
        self._boxed_seq = seq
        if self._beyond_map_m(grid, (goal.x, goal.y)) > self.cfg.goal_max_outside_m:
            return False  # _plan_to fails it (outside_map)
        m = self.cfg.goal_frame_margin_m
        g = np.array([goal.x, goal.y])
        box = (g - m, g + m)
        lo, hi = self._map_box(grid)
        if self._frame is not None:
            f_lo, (rows, cols), res = self._frame
            lo, hi = np.minimum(lo, f_lo), np.maximum(hi, f_lo + np.array([cols, rows]) * res)
        if np.all(box[0] >= lo) and np.all(box[1] <= hi):
            return False  # already inside the planning grid
        self._goal_box = box if self._goal_box is None else (np.minimum(self._goal_box[0], box[0]), np.maximum(self._goal_box[1], box[1]))
        return True

    def _planning_grid(self, grid: Any) -> tuple[np.ndarray, np.ndarray]:
        """(data, origin) the costmap is built on: the map, grown in whole cells with unknown (-1) to hold the
        goals' boxes and the previous planning grid (the grid only grows: the costmap then updates in place)."""
        res = float(grid.resolution)
        data = np.asarray(grid.data)
        lo, hi = self._map_box(grid)
        los, his = [lo], [hi]
        f = self._frame
        if f is not None and abs(f[2] - res) < 1e-9:
            off = (f[0] - lo) / res
            if np.all(np.abs(off - np.round(off)) < 1e-3):
                los.append(f[0])
                his.append(f[0] + np.array([f[1][1], f[1][0]]) * res)
        if self._goal_box is not None:
            los.append(self._goal_box[0])
            his.append(self._goal_box[1])
        n_lo = np.ceil(np.round((lo - np.min(los, axis=0)) / res, 6)).astype(int)  # cells added below / left
        n_hi = np.ceil(np.round((np.max(his, axis=0) - hi) / res, 6)).astype(int)
        origin = lo - n_lo * res
        shape = (data.shape[0] + n_lo[1] + n_hi[1], data.shape[1] + n_lo[0] + n_hi[0])
        self._frame = (origin, shape, res)
        if shape == data.shape:
            return data, lo
        out = np.full(shape, -1, dtype=data.dtype)
        out[n_lo[1]:n_lo[1] + data.shape[0], n_lo[0]:n_lo[0] + data.shape[1]] = data
        return out, origin

    def _plan_to(self, goal: Goal, pose: np.ndarray, t: float, seq: int) -> Plan:
        from dataclasses import replace

        cfg = self.cfg.planner
        if self.exploring and not self.returning:
            cfg = replace(cfg, tolerance_m=self.cfg.explore_goal_tolerance_m, allow_unknown=self.cfg.explore_allow_unknown)
        elif self.static_map is None:
            cfg = replace(cfg, allow_unknown=self.cfg.goal_allow_unknown)
        t0 = time.perf_counter()
        beyond = self._beyond_map_m(self._grid, (goal.x, goal.y)) if self.static_map is None and self._grid is not None else 0.0
        if beyond > self.cfg.goal_max_outside_m:
            res = Plan(False, np.zeros((0, 2)), "outside_map")
        else:
            res = plan(self.costmap, pose[:2], (goal.x, goal.y), cfg)
        ms = (time.perf_counter() - t0) * 1e3
        self.counters["plans"] += 1
        self.counters["plans_in_loop_thread"] += threading.get_ident() == self._loop_thread
        self.counters["plan_ms_total"] += ms
        self.counters["plan_ms_max"] = max(self.counters["plan_ms_max"], ms)
        self._last_plan_t = t
        first = seq != self._worker_goal_seq
        self._worker_goal_seq = seq
        with self._lock:
            if seq != self._goal_seq:  # the goal changed while planning
                return res
            self._replan = False
            if res.ok:
                self._plan_fails = 0
                gx, gy = res.goal_used
                self._plan = PlanOut(self.counters["plans"], seq, res.path, res.clearance_m, np.array([gx, gy]), goal.yaw, t)
                if self.goals and self.goals[-1]["status"] == "active" and self.goals[-1]["plan_m"] is None:
                    self.goals[-1]["plan_m"] = res.length_m
                self.reason = ""
            else:
                self.counters["plan_failures"] += 1
                near = None if res.nearest is None else [round(float(v), 3) for v in res.nearest]
                msg = res.reason + (f" (nearest reachable point: {near})" if near is not None else "")
                if self.exploring and not self.returning:  # move_base ABORTED: explore_lite blacklists the goal
                    self.explorer.goal_failed(np.array([goal.x, goal.y]))
                    self.counters["blacklisted"] += 1
                    self._record_goal("failed", msg)
                    self.goal, self._plan, self._replan = None, None, True
                else:
                    self._plan_fails += 1
                    if beyond > self.cfg.goal_max_outside_m:
                        msg += f" ({beyond:.1f} m beyond the map, more than goal_max_outside_m {self.cfg.goal_max_outside_m:g} m)"
                    if (res.reason in IMMEDIATE_REASONS or (first and self.static_map is not None)
                            or self._plan_fails >= self.cfg.fail_after_plans):
                        self._fail = msg  # a goal that cannot work (a saved map knows at once; a live one after a few maps)
                    elif self._plan is not None or self.state not in ("planning",):
                        self._plan = None  # lost the way (an obstacle closed it): the control side recovers
                        self.reason = msg
                        self.state = "blocked"
                    else:
                        self.reason = msg  # still planning: the map may yet show a way
        return res

    def _explore_step(self, pose: np.ndarray, t: float, seq: int, goal: Goal | None) -> None:
        """Ask the explorer for the frontier to go to on the latest map and send its goal when it is a new one
        (pre-empting the current goal, as explore_lite pre-empts move_base), or start the way home once no
        frontier worth visiting is left on two maps in a row."""
        data = self._explore_grid()
        if data is None:
            return
        choice = self.explorer.choose(data, self.costmap, pose[:2], t, self._map_seq)
        over_time = t - self._explore_t0 > self.cfg.explore_time_limit_s
        with self._lock:
            for gxy, why in self.explorer.given_up:  # progress timeouts: the goal being followed is given up
                self.counters["blacklisted"] += 1
                if goal is not None and seq == self._goal_seq and self.explorer.same_goal(gxy, (goal.x, goal.y)):
                    self._record_goal("failed", why)
                    self.goal, self._plan = None, None
                    goal = None
            self.explorer.given_up.clear()
            if seq != self._goal_seq or not self.exploring:
                return
            if choice is None or over_time:
                if self._map_seq != self._no_frontier_seq:  # count maps, not attempts
                    self._no_frontier, self._no_frontier_seq = self._no_frontier + 1, self._map_seq
                if (self._no_frontier >= 2 and t - self._explore_t0 >= self.cfg.explore_min_s) or over_time:
                    self._explore_done = True
                    self.exploration.update(state="returning", ended="time_limit" if over_time else "no_frontier", t_done=t,
                                            reason=self.explorer.done_reason if not over_time else
                                            f"explore time limit {self.cfg.explore_time_limit_s:g} s", **self.explorer.summary())
                    self.returning = True
                    if goal is not None:
                        self._record_goal("superseded", "exploration done")
                    start = self._start_pose if self._start_pose is not None else pose
                    self._new_goal(Goal(float(start[0]), float(start[1]), float(start[2])))
                return
            self._no_frontier = 0
            if choice.wait:
                return  # the explorer waits for a map that shows the view from the goal just reached
            if self.explorer.same_goal(choice.goal, self._explore_target):
                if goal is not None or self.explorer.cfg.rule == "explore_lite":
                    return  # the same target (explore_lite: also once reached; the progress timeout moves it on)
            if goal is not None:
                self._record_goal("superseded", "a better frontier" if self.explorer.cfg.rule == "gain" else "a new frontier centroid")
            self.counters["explore_goals"] += 1
            self._explore_target = choice.goal.copy()
            self._new_goal(Goal(float(choice.goal[0]), float(choice.goal[1]), None))

    def _explore_grid(self) -> np.ndarray | None:
        """The occupancy data the frontiers are searched on (the costmap's frame: the latest map)."""
        return self._last_map

    # ---- status -------------------------------------------------------------------------------
    def status_dict(self) -> dict:
        """For Snapshot.nav and metrics.json: goal, state, plan, reasons, counters, per-goal records.

        The loop calls it every tick: the dict is rebuilt only when something in it changed.
        """
        p = self._plan
        key = (self.state, self.reason, id(p), id(self.goal), len(self.goals), self.goals[-1]["status"] if self.goals else None,
               self.counters["plans"], self.counters["replans"], id(self.explorer.frontiers),
               None if self.exploration is None else self.exploration["state"])
        if key == self._status_key:
            return self._status
        self._status_key = key
        self._status = self._build_status(p)
        return self._status

    def _build_status(self, p: PlanOut | None) -> dict:
        g = self.goal
        last = self.goals[-1] if self.goals else None
        return {
            "state": self.state,
            "reason": self.reason,
            "goal_status": None if last is None else last["status"],  # the latest goal: active, succeeded, failed, canceled
            "goal_reason": "" if last is None else last["reason"],  # why it failed or was canceled ("" otherwise)
            "goal": None if g is None else [g.x, g.y, g.yaw],
            "exploring": self.exploring,
            "returning": self.returning,
            "plan": None if p is None else p.path[:: max(1, len(p.path) // 200)].copy(),
            "counters": dict(self.counters),
            "goals": [dict(x) for x in self.goals],
            "frontiers": [f.goal.tolist() for f in self.explorer.frontiers if f.goal is not None],
            "exploration": None if self.exploration is None else dict(self.exploration),
        }


def parse_goal_arg(text: str) -> Goal:
    """``--goal X,Y[,YAW]`` (metres, metres, radians; world frame) -> Goal; ConfigError says what is wrong."""
    from spider.errors import ConfigError

    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise ConfigError(f"--goal must be X,Y or X,Y,YAW (metres, metres, radians; world frame), got {text!r}")
    return Goal(values[0], values[1], values[2] if len(values) == 3 else None)


class NavTask:
    """A command source for `spider run --goal/--explore`: hands its goal to the navigator on the first
    tick (an event through the command stack) and asks the run to end once the navigator is done."""

    def __init__(self, navigator: Navigator, task: Goal | Explore) -> None:
        self.navigator, self.task = navigator, task
        self.name = "goal" if isinstance(task, Goal) else "explore"
        self._given = False

    def command(self, t: float) -> None:
        return None

    def events(self) -> list:
        if self._given:
            return []
        self._given = True
        return [self.task]

    @property
    def done(self) -> bool:
        return self._given and not self.navigator.active


def navigator_metrics(navigator: Navigator) -> dict:
    """The navigation part of metrics.json: goals reached / failed with reasons, time and path length per goal."""
    goals = [g for g in navigator.goals if g.get("kind") != "explore"]
    keys = ("goal", "kind", "status", "reason", "time_s", "path_m", "plan_m", "start", "end")
    return {
        "goals_reached": sum(1 for g in goals if g["status"] == "succeeded"),
        "goals_failed": sum(1 for g in goals if g["status"] == "failed"),
        "goals": [{k: g.get(k) for k in keys} for g in goals],
        "explore_goals": sum(1 for g in navigator.goals if g.get("kind") == "explore"),
        "exploration": None if navigator.exploration is None else dict(navigator.exploration),
        "nav_counters": dict(navigator.counters),
    }
