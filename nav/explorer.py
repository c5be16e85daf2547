"""The explorer: picks the next frontier to visit, blacklists the unreachable, says when it is done.

Two selection rules, chosen by name so the benchmark runs both in the same harness:

- ``explore_lite`` (the baseline, m-explore's explore_lite): lowest
  potential_scale * Euclidean distance to the frontier - gain_scale * frontier size, re-chosen at
  every map update (it switches whenever another frontier becomes cheaper); the goal is the
  frontier's centroid snapped to the nearest reachable cell; a goal that cannot be planned to or
  brings no progress for ``progress_timeout_s`` is blacklisted.
- ``gain`` (ours): information gain per metre of the *real* path, gain_m2 / (travel_m + 1), where
  travel_m comes from one Dijkstra distance field over the costmap (so a frontier behind a wall is
  as far as the way round it, and one that cannot be reached is skipped without a wasted attempt)
  and the gain is the unknown area within the lidar's useful reach of the frontier; the current
  target is kept until it is reached or gone unless another scores ``hysteresis`` times better
  (no dithering between two frontiers). The goal is the reachable cell within ``reach_m`` of the
  frontier as near to it as the robot can stand, so it sees past it; a frontier still there once its
goal is reached is blacklisted (nothing more to see from where the robot can go).

Both stop when no frontier at least ``min_frontier_size_m`` long is left that is not blacklisted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from nav.costmap import Costmap
from nav.frontiers import Frontier, explore_lite_cost, fill_beam_gaps, find_frontiers, gain_score
from nav.planner import PlannerConfig, distance_field

RULES = ("gain", "explore_lite")


@dataclass(frozen=True)
class ExplorerConfig:
    rule: str = "gain"
    potential_scale: float = 3.0  # explore_lite's defaults
    gain_scale: float = 1.0
    min_frontier_size_m: float = 0.5
    gain_radius_m: float = 2.5  # unknown area counted around a frontier [m]
    reach_m: float = 0.6  # how far from the frontier a goal cell may be (it only has to see past it) [m]
    blacklist_radius_m: float = 0.5
    goal_cost_max: int = 128  # goal cells cheaper than this (Nav2 cost: >= 253 touches; 128 is ~0.1 m further out)
    hysteresis: float = 1.5
    progress_timeout_s: float | None = None  # None: 30 s for explore_lite (its progress_timeout), 15 s for gain
    progress_min_m: float = 0.1  # less than this much closer to the goal in the timeout: no progress
    goal_time_base_s: float = 5.0  # gain rule: a goal not reached within base + per_m * path length is given up
    goal_time_per_m_s: float | None = 5.0  # (about 1.4 times the path at the gait's 0.27 m/s top speed) [s], [s/m]
    same_goal_m: float = 1.0  # gain rule: a goal this near the last one is the same goal (progress clock kept) [m]
    blacklist_overlap: float = 0.5  # gain rule: a frontier this much on a blacklisted one's cells is that one
    beam_gap_cells: int = 2  # gain rule: unknown slivers between far lidar beams up to ~2x this wide are no frontier
    blind_margin_m: float = 0.15  # the lidar's blind disk is this much wider than the footprint [m]
    trail_step_m: float = 0.1  # the robot's trail is kept at this spacing (footprint clearing) [m]
    known_free_thresh: int | None = 25  # gain rule: cells between this and the costmap's free_thresh are still
    # unseen (frontier material): the exploration score, like map.pgm, only counts cells below 25 % as mapped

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


@dataclass
class Explorer:
    cfg: ExplorerConfig = field(default_factory=ExplorerConfig)
    blacklist: list = field(default_factory=list)  # (2,) world points
    current: Choice | None = None
    frontiers: list = field(default_factory=list)  # of the last update
    trail: list = field(default_factory=list)  # (2,) world points where the robot has stood
    blacklist_cells: set = field(default_factory=set)  # world cell keys of blacklisted frontiers (gain rule)
    _res: float = 0.0
    _best_dist: float = math.inf
    _progress_t: float = 0.0
    _deadline: float = math.inf

    def blacklisted(self, xy: np.ndarray) -> bool:
        r = self.cfg.blacklist_radius_m
        return any(math.hypot(xy[0] - b[0], xy[1] - b[1]) <= r for b in self.blacklist)

    def add_blacklist(self, xy: np.ndarray) -> None:
        """Blacklist a goal; the gain rule also blacklists its frontier's cells (grown by two cells), so the
        same frontier is not tried again from another goal a metre on (a shadow behind furniture has many)."""
        xy = np.asarray(xy, dtype=float)
        self.blacklist.append(xy.copy())
        cur = self.current
        if self.cfg.rule == "gain" and cur is not None and math.hypot(*(cur.goal - xy)) <= 0.3 and self._res:
            keys = np.floor(cur.frontier.cells_xy / self._res).astype(np.int64)
            for dr in range(-2, 3):
                for dc in range(-2, 3):
                    self.blacklist_cells.update(((keys[:, 0] + dr) * 1_000_003 + keys[:, 1] + dc).tolist())
        self.current = None

    def _frontier_blacklisted(self, f: Frontier) -> bool:
        if not self.blacklist_cells:
            return False
        keys = np.floor(f.cells_xy / self._res).astype(np.int64)
        hit = np.fromiter((k in self.blacklist_cells for k in (keys[:, 0] * 1_000_003 + keys[:, 1]).tolist()), bool, len(keys))
        return hit.mean() >= self.cfg.blacklist_overlap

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

    def choose(self, data: np.ndarray, costmap: Costmap, robot_xy: np.ndarray, t: float) -> Choice | None:
        """The frontier to go to now (None: nothing worth visiting is left) on the latest map."""
        cfg = self.cfg
        res, origin = costmap.resolution, costmap.origin
        if cfg.rule == "gain":  # explore_lite's frontier search takes the map as it is
            data = fill_beam_gaps(data, cfg.beam_gap_cells)
        data, stood = self.footprint_cleared(data, costmap, robot_xy)
        self._res = res
        known = cfg.known_free_thresh if cfg.rule == "gain" else None  # explore_lite: the costmap's free/unknown
        fronts = find_frontiers(data, res, origin, robot_xy, cfg.min_frontier_size_m, cfg.gain_radius_m, costmap.cfg.free_thresh, known,
                                exclude=stood)
        field_m = distance_field(costmap, robot_xy, PlannerConfig(allow_unknown=False))
        k = max(int(round(cfg.reach_m / res)), 1)
        live = []
        for f in fronts:
            goal, travel = self._goal_of(f, field_m, costmap, k)
            if goal is None or self.blacklisted(goal) or self.blacklisted(f.centroid) or self._frontier_blacklisted(f):
                continue
            f.goal, f.travel_m = goal, travel
            live.append(f)
        self.frontiers = live
        if not live:
            self.current = None
            return None
        if cfg.rule == "explore_lite":
            costs = [explore_lite_cost(f, cfg.potential_scale, cfg.gain_scale) for f in live]
            i = int(np.argmin(costs))
            best = Choice(live[i].goal, live[i], -costs[i], len(live))
        else:
            scores = [gain_score(f) for f in live]
            i = int(np.argmax(scores))
            best = Choice(live[i].goal, live[i], scores[i], len(live))
            if self.current is not None:
                keep = [f for f in live if math.hypot(*(f.goal - self.current.goal)) <= 2 * cfg.reach_m]
                if keep:
                    cur = max(keep, key=gain_score)
                    if best.score < cfg.hysteresis * gain_score(cur):
                        best = Choice(self.current.goal, cur, gain_score(cur), len(live))
        self._track(best, robot_xy, t)
        return self.current

    def _goal_of(self, f: Frontier, field_m: np.ndarray, costmap: Costmap, k: int) -> tuple[np.ndarray | None, float]:
        """A reachable cell within ``k`` cells of the frontier: nearest along the path (gain) or to the centroid (explore_lite)."""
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
        if self.cfg.rule == "explore_lite":
            xy = costmap.cell_to_world(np.stack([rr + r0, cc + c0], axis=1))
            i = int(np.argmin(np.hypot(*(xy - f.centroid).T)))
        else:  # as near the frontier as the robot can stand (so it sees past it), then the shortest way there
            i = int(np.argmin(to_front[rr, cc] + 0.05 * d[rr, cc]))
        return costmap.cell_to_world(np.array([rr[i] + r0, cc[i] + c0])), float(d[rr[i], cc[i]])

    def _track(self, best: Choice, robot_xy: np.ndarray, t: float) -> None:
        """Progress bookkeeping for the progress timeout (explore_lite's)."""
        # explore_lite: any other goal point is a new goal; ours: the goal of a frontier moves a cell or two with
        # each map, which must not restart its progress clock and time budget (it would never time out)
        same_m = 1e-6 if self.cfg.rule == "explore_lite" else self.cfg.same_goal_m
        new = self.current is None or math.hypot(*(best.goal - self.current.goal)) > same_m
        self.current = best
        d = math.hypot(*(best.goal - np.asarray(robot_xy)[:2]))
        if new:
            self._best_dist, self._progress_t = d, t
            if self.cfg.rule == "gain" and self.cfg.goal_time_per_m_s is not None:  # a time budget from the real path's length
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
        """No progress towards the current goal for ``timeout_s`` or over its time budget: the caller blacklists it."""
        return self.current is not None and (t - self._progress_t > self.timeout_s or t > self._deadline)
