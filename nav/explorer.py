"""The explorer: picks the next frontier to visit, blacklists the unreachable, says when it is done.

Two selection rules, chosen by name so the benchmark runs both in the same harness (same
navigator, costmap, planner and controller; only the choice of the next goal differs):

- ``explore_lite`` (the baseline: m-explore's explore_lite, ``Explore::makePlan``, as its code does it):
  frontiers connected to the robot's free space (``explore_lite_frontiers``) of at least
  ``min_frontier_size_m``; cost = potential_scale * min_distance * resolution - gain_scale * size
  (its ``frontierCost``, the resolution factor included: ``lite_resolution_scaled``); the cheapest
  frontier whose centroid is not on the blacklist (|dx| and |dy| within 5 cells) is the target and
  its *centroid* is the goal sent to the navigator (move_base), re-chosen every 1/planner_frequency s
  (a new centroid is a new goal: the navigator is pre-empted). Progress = the frontier's min_distance
  shrinking; none for ``progress_timeout`` (30 s) blacklists the target; a goal the navigator gives up on
  (move_base ABORTED) is blacklisted too. A goal reached whose frontier is still there is chosen again
  (the same centroid is not re-sent: the robot waits for the progress timeout, as explore_lite does).
- ``gain`` (ours): information gain per metre of the *real* path, visible_m2 / (travel_m + 1), where
  travel_m comes from one Dijkstra distance field over the costmap (a frontier behind a wall is as far
  as the way round it, one that cannot be reached is skipped without a wasted attempt) and the gain is
  the unknown area a 360-degree lidar would see from the goal (rays cast within ``sensor_range_m``,
  walls block), not the frontier's length; the goal is the reachable cell within ``reach_m`` of the
  frontier as near to it as the robot can stand (it sees past it); the current target is kept unless
  another scores ``hysteresis`` times better (no dithering); a given-up frontier is blacklisted as a
  whole (its cells), not as a point; a frontier still there once its goal was reached and a map shows
  the view from there is blacklisted (nothing more to see from where the robot can go). Stop rule:
  nothing left that would show at least ``min_gain_m2`` of unknown area (coverage-aware: a sliver
  behind a table is not worth the walk), besides explore_lite's minimum frontier size.

Both are done when no frontier worth visiting is left; ``done_reason`` says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from nav.costmap import Costmap
from nav.frontiers import (Frontier, explore_lite_cost, explore_lite_frontiers, fill_beam_gaps, find_frontiers, gain_score,
                           unseen_mask, visible_unknown_m2)
from nav.planner import PlannerConfig, distance_field

RULES = ("gain", "explore_lite")


@dataclass(frozen=True)
class ExplorerConfig:
    rule: str = "gain"
    # explore_lite's parameters, its defaults (explore.launch's planner_frequency is 0.33; the node's default 1.0)
    potential_scale: float = 3.0
    gain_scale: float = 1.0
    orientation_scale: float = 0.0  # explore_lite's (0: heading plays no part, as there)
    min_frontier_size_m: float = 0.5
    planner_frequency_hz: float = 1.0  # explore_lite: re-choose this often [Hz]
    lite_resolution_scaled: bool = True  # explore_lite's frontierCost multiplies min_distance [m] by the resolution too
    lite_blacklist_cells: int = 5  # explore_lite's goalOnBlacklist tolerance (|dx|, |dy| < 5 cells)
    progress_timeout_s: float | None = None  # None: 30 s for explore_lite (its progress_timeout), 15 s for gain
    # ours
    sensor_range_m: float = 4.0  # gain: unknown area counted within this of the goal, rays stopped by walls [m]
    gain_radius_m: float = 2.5  # (the frontier's box-filter gain, kept as the frontier's ``gain_m2``) [m]
    min_gain_m2: float = 0.6  # gain: a frontier that would show less unknown area than this is not worth the walk [m^2]
    reach_m: float = 0.6  # how far from the frontier a goal cell may be (it only has to see past it) [m]
    blacklist_radius_m: float = 0.5
    goal_cost_max: int = 128  # goal cells cheaper than this (Nav2 cost: >= 253 touches; 128 is ~0.1 m further out)
    hysteresis: float = 1.5
    progress_min_m: float = 0.1  # gain: less than this much closer to the goal in the timeout: no progress
    goal_time_base_s: float = 5.0  # gain rule: a goal not reached within base + per_m * path length is given up
    goal_time_per_m_s: float | None = 5.0  # (about 1.4 times the path at the gait's 0.27 m/s top speed) [s], [s/m]
    same_goal_m: float = 1.0  # gain rule: a goal this near the last one is the same goal (progress clock kept) [m]
    blacklist_overlap: float = 0.5  # gain rule: a frontier this much on a blacklisted one's cells is that one
    beam_gap_cells: int = 2  # gain rule: unknown slivers between far lidar beams up to ~2x this wide are no frontier
    blind_margin_m: float = 0.15  # the lidar's blind disk is this much wider than the footprint [m]
    trail_step_m: float = 0.1  # the robot's trail is kept at this spacing (footprint clearing) [m]
    known_free_thresh: int | None = 25  # gain rule: cells between this and the costmap's free_thresh are still
    # unseen (frontier material): the exploration score, like map.pgm, only counts cells below 25 % as mapped
    reached_maps: int = 2  # gain: maps to wait after reaching a goal before its frontier, still there, is blacklisted
    view_m: float = 0.0  # gain: a goal may stand up to this far from its frontier, chosen for the most unknown area in view per
    # path metre (next-best-view); a frontier still there once seen from there is then approached (reach_m) before it is given up
    view_candidates: int = 12  # gain: viewpoints tried per frontier (spread over their path distance)

    def __post_init__(self) -> None:
        if self.rule not in RULES:
            raise ValueError(f"unknown exploration rule '{self.rule}'; choose one of {', '.join(RULES)}")


@dataclass
class Choice:
    goal: np.ndarray  # (2,) world [m]
    frontier: Frontier
    score: float
    candidates: int  # frontiers considered (not blacklisted)
    reason: str = ""
    wait: bool = False  # gain: keep what the robot does (a map that shows the view from the reached goal is due)


@dataclass
class Explorer:
    cfg: ExplorerConfig = field(default_factory=ExplorerConfig)
    blacklist: list = field(default_factory=list)  # (2,) world points
    current: Choice | None = None
    frontiers: list = field(default_factory=list)  # of the last update
    trail: list = field(default_factory=list)  # (2,) world points where the robot has stood
    blacklist_cells: set = field(default_factory=set)  # world cell keys of blacklisted frontiers (gain rule)
    approach_cells: set = field(default_factory=set)  # gain with view_m: frontiers seen from a viewpoint and still there
    done_reason: str = ""
    given_up: list = field(default_factory=list)  # (goal, reason) timed out since the navigator last looked (it records them)
    counts: dict = field(default_factory=lambda: {"chosen": 0, "timeouts": 0, "failed": 0, "reached": 0, "reached_still_there": 0,
                                                  "small_gain": 0})
    _res: float = 0.0
    _best_dist: float = math.inf
    _progress_t: float = 0.0
    _deadline: float = math.inf
    _reached: np.ndarray | None = None
    _reached_seq: int = -1
    _last_t: float = -math.inf

    # ---- what the navigator tells it -----------------------------------------------------------
    def due(self, t: float, new_map: bool) -> bool:
        """Time for a new choice: explore_lite every 1/planner_frequency s; ours on every new map."""
        if self.cfg.rule == "explore_lite":
            return t - self._last_t >= 1.0 / self.cfg.planner_frequency_hz - 1e-9
        return new_map

    def same_goal(self, a, b) -> bool:
        """Whether goal ``a`` is the goal being pursued, ``b`` (explore_lite: the very same point; ours: within 0.3 m)."""
        if a is None or b is None:
            return False
        d = math.hypot(a[0] - b[0], a[1] - b[1])
        return d < 1e-9 if self.cfg.rule == "explore_lite" else d < 0.3

    def goal_reached(self, xy, map_seq: int) -> None:
        self.counts["reached"] += 1
        self._reached, self._reached_seq = np.asarray(xy, dtype=float).copy(), int(map_seq)

    def goal_failed(self, xy) -> None:
        """The navigator gave the goal up (no plan, stuck): blacklisted (explore_lite: move_base ABORTED)."""
        self.counts["failed"] += 1
        self.add_blacklist(xy)

    def summary(self) -> dict:
        return {"blacklisted": len(self.blacklist), "frontiers_left": len(self.frontiers), **self.counts}

    # ---- blacklist -------------------------------------------------------------------------------
    def blacklisted(self, xy: np.ndarray) -> bool:
        if self.cfg.rule == "explore_lite":  # goalOnBlacklist: within 5 cells in x and in y
            tol = self.cfg.lite_blacklist_cells * (self._res or 0.05)
            return any(abs(xy[0] - b[0]) < tol and abs(xy[1] - b[1]) < tol for b in self.blacklist)
        r = self.cfg.blacklist_radius_m
        return any(math.hypot(xy[0] - b[0], xy[1] - b[1]) <= r for b in self.blacklist)

    def add_blacklist(self, xy: np.ndarray) -> None:
        """Blacklist a goal; the gain rule also blacklists its frontier's cells (grown by two cells), so the
        same frontier is not tried again from another goal a metre on (a shadow behind furniture has many)."""
        xy = np.asarray(xy, dtype=float)
        self.blacklist.append(xy.copy())
        cur = self.current
        if self.cfg.rule == "gain" and cur is not None and math.hypot(*(cur.goal - xy)) <= 0.3 and self._res:
            self._blacklist_frontier(cur.frontier)
        self.current = None

    def _blacklist_frontier(self, f: Frontier) -> None:
        self._mark(self.blacklist_cells, f)

    def _mark(self, cells: set, f: Frontier) -> None:
        """Add a frontier's world cells (grown by two cells) to ``cells``."""
        keys = np.floor(f.cells_xy / self._res).astype(np.int64)
        for dr in range(-2, 3):
            for dc in range(-2, 3):
                cells.update(((keys[:, 0] + dr) * 1_000_003 + keys[:, 1] + dc).tolist())

    def _on(self, cells: set, f: Frontier) -> bool:
        """Whether ``blacklist_overlap`` of a frontier's cells are in ``cells``."""
        if not cells:
            return False
        keys = np.floor(f.cells_xy / self._res).astype(np.int64)
        hit = np.fromiter((k in cells for k in (keys[:, 0] * 1_000_003 + keys[:, 1]).tolist()), bool, len(keys))
        return hit.mean() >= self.cfg.blacklist_overlap

    def _frontier_blacklisted(self, f: Frontier) -> bool:
        return self._on(self.blacklist_cells, f)

    def _approach_only(self, f: Frontier) -> bool:
        return self._on(self.approach_cells, f)

    # ---- the map ---------------------------------------------------------------------------------
    def note_pose(self, xy: np.ndarray) -> None:
        """Where the robot has stood (kept every ``trail_step_m``): free space, whatever the lidar saw of it."""
        xy = np.asarray(xy, dtype=float)[:2]
        if not self.trail or math.hypot(*(xy - self.trail[-1])) >= self.cfg.trail_step_m:
            self.trail.append(xy.copy())

    def footprint_cleared(self, data: np.ndarray, costmap: Costmap, robot_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """``data`` with the cells under the robot's footprint along its trail marked free (Nav2's footprint
        clearing): the lidar does not see the floor under the robot, and that blind disk would otherwise be a
        frontier that moves with it (goals next to the robot, reached at once, then blacklisted)."""
        pts = np.vstack([np.asarray(self.trail).reshape(-1, 2), np.asarray(robot_xy, dtype=float)[:2][None]])
        res, origin = costmap.resolution, np.asarray(costmap.origin, dtype=float)[:2]
        rc = np.floor((pts - origin) / res).astype(int)[:, ::-1]
        h, w = data.shape
        rc = rc[(rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)]
        if not len(rc):
            return data, None
        k = max(int(math.ceil((costmap.cfg.robot_radius_m + self.cfg.blind_margin_m) / res)), 1)
        yy, xx = np.mgrid[-k:k + 1, -k:k + 1]
        disk = yy ** 2 + xx ** 2 <= k * k
        mark = np.zeros(data.shape, dtype=bool)
        mark[rc[:, 0], rc[:, 1]] = True
        mark = ndimage.binary_dilation(mark, structure=disk)
        out = data.copy()
        out[mark & (data < 0)] = costmap.cfg.free_thresh - 1  # unknown under the robot: free (walls stay) ...
        return out, mark  # ... and no frontier cell lies where the robot has stood

    # ---- the choice ------------------------------------------------------------------------------
    def choose(self, data: np.ndarray, costmap: Costmap, robot_xy: np.ndarray, t: float, map_seq: int = 0) -> Choice | None:
        """The frontier to go to now (None: nothing worth visiting is left, ``done_reason`` says why)."""
        self._last_t = t
        self._res = costmap.resolution
        robot_xy = np.asarray(robot_xy, dtype=float)[:2]
        if self.cfg.rule == "explore_lite":
            return self._choose_lite(data, costmap, robot_xy, t)
        return self._choose_gain(data, costmap, robot_xy, t, map_seq)

    def _choose_lite(self, data: np.ndarray, costmap: Costmap, robot_xy: np.ndarray, t: float) -> Choice | None:
        """``Explore::makePlan``: the cheapest frontier not blacklisted; its centroid is the goal."""
        cfg = self.cfg
        data, stood = self.footprint_cleared(data, costmap, robot_xy)
        fronts = explore_lite_frontiers(data, costmap.resolution, costmap.origin, robot_xy, cfg.min_frontier_size_m,
                                        costmap.cfg.free_thresh, exclude=stood)
        res = costmap.resolution if cfg.lite_resolution_scaled else None
        fronts.sort(key=lambda f: explore_lite_cost(f, cfg.potential_scale, cfg.gain_scale, res))
        for f in fronts:
            f.goal = f.centroid
        self.frontiers = fronts
        while True:
            f = next((f for f in fronts if not self.blacklisted(f.centroid)), None)
            if f is None:
                self.current = None
                self.done_reason = (f"no frontier left ({len(fronts)} blacklisted)" if fronts else "no frontier left")
                return None
            target = f.centroid
            same = self.current is not None and np.array_equal(self.current.goal, target)
            if not same or self._best_dist > f.min_distance_m:  # a different goal, or progress
                self._progress_t, self._best_dist = t, f.min_distance_m
            self.current = Choice(target.copy(), f, -explore_lite_cost(f, cfg.potential_scale, cfg.gain_scale, res), len(fronts))
            self._deadline = math.inf
            if t - self._progress_t > self.timeout_s:  # no progress for progress_timeout: blacklist, choose again
                self.counts["timeouts"] += 1
                self.given_up.append((target.copy(), f"no progress for {self.timeout_s:g} s (blacklisted)"))
                self.blacklist.append(target.copy())
                self.current = None
                continue
            self.counts["chosen"] += 1
            return self.current

    def _choose_gain(self, data: np.ndarray, costmap: Costmap, robot_xy: np.ndarray, t: float, map_seq: int) -> Choice | None:
        cfg = self.cfg
        res, origin = costmap.resolution, costmap.origin
        if self.current is not None and self.timed_out(t):
            self.counts["timeouts"] += 1
            self.given_up.append((self.current.goal.copy(), f"no progress for {self.timeout_s:g} s or over its time budget (blacklisted)"))
            self.add_blacklist(self.current.goal)
        data = fill_beam_gaps(data, cfg.beam_gap_cells)
        data, stood = self.footprint_cleared(data, costmap, robot_xy)
        fronts = find_frontiers(data, res, origin, robot_xy, cfg.min_frontier_size_m, cfg.gain_radius_m, costmap.cfg.free_thresh,
                                cfg.known_free_thresh, exclude=stood)
        field_m = distance_field(costmap, robot_xy, PlannerConfig(allow_unknown=False))
        k = max(int(round(cfg.reach_m / res)), 1)
        unknown = unseen_mask(data, costmap.cfg.free_thresh, cfg.known_free_thresh)
        wall = data >= costmap.cfg.occupied_thresh
        live, small = [], 0
        for f in fronts:
            if self._frontier_blacklisted(f):
                continue
            goal, travel = self._goal_of(f, field_m, costmap, k)
            if goal is None or self.blacklisted(goal) or self.blacklisted(f.centroid):
                continue
            f.goal, f.travel_m = goal, travel
            f.visible_m2 = visible_unknown_m2(unknown, wall, costmap.world_to_cell(goal), res, cfg.sensor_range_m)
            if cfg.view_m > cfg.reach_m and not self._approach_only(f):
                self._best_view(f, field_m, costmap, unknown, wall)
            if f.visible_m2 < cfg.min_gain_m2:  # coverage-aware stop rule: too little left to see from there
                small += 1
                continue
            f.gain_m2 = f.visible_m2
            live.append(f)
        self.counts["small_gain"] = small
        self.frontiers = live
        if not live:
            self.current = None
            self.done_reason = (f"no frontier worth visiting: {len(fronts)} frontiers >= {cfg.min_frontier_size_m:g} m, "
                                f"{small} would show < {cfg.min_gain_m2:g} m^2, {len(self.blacklist)} goals blacklisted")
            return None
        scores = [gain_score(f) for f in live]
        i = int(np.argmax(scores))
        best = Choice(live[i].goal, live[i], scores[i], len(live))
        if self.current is not None:
            keep = [f for f in live if math.hypot(*(f.goal - self.current.goal)) <= 2 * cfg.reach_m]
            if keep:
                cur = max(keep, key=gain_score)
                if best.score < cfg.hysteresis * gain_score(cur):
                    best = Choice(self.current.goal, cur, gain_score(cur), len(live))
        if self._reached is not None and math.hypot(*(best.goal - self._reached)) <= 0.3:
            # its goal was reached and the frontier is still there: nothing more to see from where the robot can go,
            # once a map holds what the robot saw from there (until then: wait, stepping in place)
            if map_seq < self._reached_seq + cfg.reached_maps:
                return Choice(best.goal, best.frontier, best.score, len(live), wait=True)
            self.counts["reached_still_there"] += 1
            if cfg.view_m > cfg.reach_m and not self._approach_only(best.frontier):
                self._mark(self.approach_cells, best.frontier)  # seen from afar and still there: walk up to it next
            else:
                self._blacklist_frontier(best.frontier)
                self.blacklist.append(best.goal.copy())
            self._reached = None
            self.current = None
            return self._choose_gain(data, costmap, robot_xy, t, map_seq)  # (each pass blacklists one: bounded)
        self._track(best, robot_xy, t)
        self.counts["chosen"] += 1
        return self.current

    def _goal_of(self, f: Frontier, field_m: np.ndarray, costmap: Costmap, k: int) -> tuple[np.ndarray | None, float]:
        """A reachable cell within ``k`` cells of the frontier, as near the frontier as the robot can stand (so it
        sees past it), then the shortest way there."""
        h, w = field_m.shape
        r0, c0 = np.maximum(f.cells.min(axis=0) - k, 0)
        r1, c1 = np.minimum(f.cells.max(axis=0) + k + 1, (h, w))
        win = np.zeros((r1 - r0, c1 - c0), dtype=bool)
        win[f.cells[:, 0] - r0, f.cells[:, 1] - c0] = True
        to_front = ndimage.distance_transform_edt(~win) * costmap.resolution  # [m] to the nearest frontier cell
        clear = costmap.cost[r0:r1, c0:c1] < self.cfg.goal_cost_max  # a goal the robot can stand on with room to spare
        d = np.where((to_front <= k * costmap.resolution) & clear, field_m[r0:r1, c0:c1], np.inf)
        if not np.isfinite(d).any():
            return None, math.inf
        rr, cc = np.nonzero(np.isfinite(d))
        i = int(np.argmin(to_front[rr, cc] + 0.05 * d[rr, cc]))
        return costmap.cell_to_world(np.array([rr[i] + r0, cc[i] + c0])), float(d[rr[i], cc[i]])

    def _best_view(self, f: Frontier, field_m: np.ndarray, costmap: Costmap, unknown: np.ndarray, wall: np.ndarray) -> None:
        """Next-best view: among reachable cells within ``view_m`` of the frontier (a few, spread over their path
        distance), the one with the most unknown area in view per path metre; ``f.goal`` etc. move there if it beats
        the stand-next-to-it goal."""
        cfg, res = self.cfg, costmap.resolution
        k = int(round(cfg.view_m / res))
        h, w = field_m.shape
        r0, c0 = np.maximum(f.cells.min(axis=0) - k, 0)
        r1, c1 = np.minimum(f.cells.max(axis=0) + k + 1, (h, w))
        win = np.zeros((r1 - r0, c1 - c0), dtype=bool)
        win[f.cells[:, 0] - r0, f.cells[:, 1] - c0] = True
        to_front = ndimage.distance_transform_edt(~win) * res
        d = np.where((to_front <= cfg.view_m) & (costmap.cost[r0:r1, c0:c1] < cfg.goal_cost_max), field_m[r0:r1, c0:c1], np.inf)
        rr, cc = np.nonzero(np.isfinite(d))
        if not len(rr):
            return
        order = np.argsort(d[rr, cc], kind="stable")
        pick = order[np.unique(np.linspace(0, len(order) - 1, min(cfg.view_candidates, len(order))).astype(int))]
        best = (f.visible_m2 / (f.travel_m + 1.0), None, 0.0, 0.0)
        for i in pick:
            rc = (rr[i] + r0, cc[i] + c0)
            vis = visible_unknown_m2(unknown, wall, rc, res, cfg.sensor_range_m, n_rays=360)
            travel = float(d[rr[i], cc[i]])
            if vis >= cfg.min_gain_m2 and vis / (travel + 1.0) > best[0]:
                best = (vis / (travel + 1.0), rc, vis, travel)
        if best[1] is not None:
            f.goal, f.visible_m2, f.travel_m = costmap.cell_to_world(np.array(best[1])), best[2], best[3]

    def _track(self, best: Choice, robot_xy: np.ndarray, t: float) -> None:
        """Progress bookkeeping (gain): the goal of a frontier moves a cell or two with each map, which must not
        restart its progress clock and time budget (it would never time out)."""
        new = self.current is None or math.hypot(*(best.goal - self.current.goal)) > self.cfg.same_goal_m
        self.current = best
        d = math.hypot(*(best.goal - np.asarray(robot_xy)[:2]))
        if new:
            self._best_dist, self._progress_t = d, t
            if self.cfg.goal_time_per_m_s is not None:  # a time budget from the real path's length
                self._deadline = t + self.cfg.goal_time_base_s + self.cfg.goal_time_per_m_s * min(best.frontier.travel_m, 1e3)
            else:
                self._deadline = math.inf
        elif d < self._best_dist - self.cfg.progress_min_m:
            self._best_dist, self._progress_t = d, t

    @property
    def timeout_s(self) -> float:
        """The progress timeout [s]: ours is shorter (a frontier has many goals; a stuck one costs more than a new one)."""
        if self.cfg.progress_timeout_s is not None:
            return self.cfg.progress_timeout_s
        return 30.0 if self.cfg.rule == "explore_lite" else 15.0

    def timed_out(self, t: float) -> bool:
        """No progress towards the current goal for ``timeout_s`` or over its time budget (gain)."""
        return self.current is not None and (t - self._progress_t > self.timeout_s or t > self._deadline)
