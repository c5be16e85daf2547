"""Path follower for the omnidirectional walker: regulated pure pursuit, holonomic form.

Why regulated pure pursuit (Macenski et al. 2023, Nav2's RPP) and not a sampled-velocity
controller (DWB) or MPPI: the walker is holonomic and slow (0.27 m/s top speed, 0.5 m/s^2 slew in
the gait), so its velocity model adds almost nothing a controller could exploit; the global plan
already keeps the footprint clear of walls (inflated costmap), and the scan-based obstacle stop
(nav/obstacles.py) guards against what the plan does not know. RPP is deterministic, costs
microseconds per 50 Hz tick (MPPI costs milliseconds for its rollouts and is stochastic), has no
weights to balance, and its regulation heuristics are exactly what is asked: slow on approach,
near obstacles and in sharp turns. The holonomic form walks straight at the carrot (vx, vy in the
body frame) instead of steering a curvature, and turns the body (wz) independently: towards the
goal's yaw when one is given, else it holds its heading (the 360 deg lidar sees every way).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from se2 import wrap1 as wrap


@dataclass(frozen=True)
class ControllerConfig:
    """Nav2 RPP's parameter names where they mean the same."""

    desired_linear_vel: float = 0.25  # [m/s] cruise speed (the gait's limit is applied on top)
    max_yaw_rate: float = 0.8  # [rad/s]
    lookahead_dist: float = 0.45  # [m] nominal
    min_lookahead_dist: float = 0.25
    max_lookahead_dist: float = 0.6
    lookahead_time: float = 1.8  # [s] lookahead = speed * time, clipped
    approach_velocity_scaling_dist: float = 0.6  # [m] of remaining path over which it slows down
    min_approach_linear_velocity: float = 0.04  # [m/s]
    cost_scaling_dist: float = 0.25  # [m] of clearance beyond the footprint below which it slows
    cost_scaling_gain: float = 1.0
    regulated_linear_scaling_min_speed: float = 0.08  # [m/s] floor of the clearance/curvature regulation
    curvature_slowdown: float = 0.6  # speed fraction lost over a 90 deg turn of the path ahead
    yaw_gain: float = 1.5  # [1/s] wz = gain * yaw error
    robot_radius_m: float = 0.29


@dataclass(frozen=True)
class GoalCheckerConfig:
    """Nav2's SimpleGoalChecker: xy first (stateful: once inside it stays reached), then yaw."""

    xy_goal_tolerance: float = 0.10  # [m]
    yaw_goal_tolerance: float = 0.15  # [rad]


class GoalChecker:
    """Stateful xy + yaw goal check (Nav2's SimpleGoalChecker with stateful: true)."""

    def __init__(self, cfg: GoalCheckerConfig | None = None) -> None:
        self.cfg = cfg or GoalCheckerConfig()
        self.xy_reached = False

    def reset(self) -> None:
        self.xy_reached = False

    def check(self, pose: np.ndarray, goal_xy: np.ndarray, goal_yaw: float | None) -> bool:
        if not self.xy_reached and math.hypot(goal_xy[0] - pose[0], goal_xy[1] - pose[1]) <= self.cfg.xy_goal_tolerance:
            self.xy_reached = True
        if not self.xy_reached:
            return False
        return goal_yaw is None or abs(wrap(goal_yaw - pose[2])) <= self.cfg.yaw_goal_tolerance


class PurePursuit:
    """Holonomic regulated pure pursuit on one path; ``compute`` once per tick."""

    def __init__(self, cfg: ControllerConfig | None = None, max_speed_mps: float = 0.27, max_yaw_rate_rad_s: float = 1.0) -> None:
        self.cfg = cfg or ControllerConfig()
        self.max_speed = float(min(self.cfg.desired_linear_vel, max_speed_mps))
        self.max_wz = float(min(self.cfg.max_yaw_rate, max_yaw_rate_rad_s))
        self.path = np.zeros((0, 2))
        self.clearance = np.zeros(0)
        self._s = np.zeros(0)  # arc length at each waypoint [m]
        self._idx = 0
        self.hold_yaw: float | None = None
        self.last: dict = {}

    def set_path(self, path: np.ndarray, clearance_m: np.ndarray | None = None, hold_yaw: float | None = None) -> None:
        """A new path (N, 2) [m] with each waypoint's clearance to the nearest obstacle [m]."""
        self.path = np.asarray(path, dtype=float).reshape(-1, 2)
        n = len(self.path)
        self.clearance = np.full(n, np.inf) if clearance_m is None or len(clearance_m) != n else np.asarray(clearance_m, float)
        self._s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.path, axis=0).T))]) if n > 1 else np.zeros(n)
        self._idx = 0
        self.hold_yaw = hold_yaw

    @property
    def remaining_m(self) -> float:
        return float(self._s[-1] - self._s[self._idx]) if len(self._s) else 0.0

    def _closest(self, xy: np.ndarray) -> int:
        """Index of the nearest waypoint, searched forward from the last one (no jumping back along the path)."""
        i0 = self._idx
        s_hi = self._s[i0] + 2.0 * self.cfg.max_lookahead_dist + 0.5
        i1 = int(np.searchsorted(self._s, s_hi)) + 1
        seg = self.path[i0:i1]
        k = int(np.argmin(np.hypot(seg[:, 0] - xy[0], seg[:, 1] - xy[1])))
        self._idx = i0 + k
        return self._idx

    def compute(self, pose: np.ndarray, goal_yaw: float | None, speed_now: float, xy_reached: bool = False) -> np.ndarray:
        """Body twist (vx, vy, wz) [m/s, m/s, rad/s] for this tick.

        ``speed_now``: the executed speed (for the lookahead); ``xy_reached``: the goal checker has the
        position, only the yaw is left. The scan's free distance caps the result in the navigator
        (nav/obstacles.py ``stoppable_speed``, the one "never faster than you can stop" rule).
        """
        cfg = self.cfg
        x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
        target_yaw = goal_yaw if goal_yaw is not None else self.hold_yaw
        wz = 0.0 if target_yaw is None else float(np.clip(cfg.yaw_gain * wrap(target_yaw - yaw), -self.max_wz, self.max_wz))
        if xy_reached or len(self.path) < 2:
            self.last = {"v": 0.0, "carrot": None}
            return np.array([0.0, 0.0, wz])
        xy = np.array([x, y])
        i = self._closest(xy)
        look = float(np.clip(speed_now * cfg.lookahead_time, cfg.min_lookahead_dist, cfg.max_lookahead_dist))
        i_hi = int(np.searchsorted(self._s, self._s[i] + 2.0 * look + 0.2)) + 1  # a window: the carrot is within it
        d = np.hypot(self.path[i:i_hi, 0] - x, self.path[i:i_hi, 1] - y)
        beyond = np.flatnonzero(d >= look)
        j = i + int(beyond[0]) if beyond.size else len(self.path) - 1
        carrot = self.path[j]
        to = carrot - xy
        dist = float(np.hypot(*to))
        remaining = float(self._s[-1] - self._s[i]) + float(np.hypot(*(self.path[i] - xy)))
        v = self.max_speed
        # curvature: the turn of the path over the next lookahead (a holonomic base tracks a corner better slowly)
        k2 = int(np.searchsorted(self._s, self._s[j] + look))
        if k2 < len(self.path) and j > i:
            a1 = math.atan2(*(self.path[j] - self.path[i])[::-1])
            a2 = math.atan2(*(self.path[k2] - self.path[j])[::-1])
            turn = abs(wrap(a2 - a1))
            v *= max(1.0 - cfg.curvature_slowdown * min(turn / (math.pi / 2), 1.0), 0.0)
        # clearance to obstacles along the stretch being walked
        c = float(np.min(self.clearance[i:j + 1])) if j >= i else math.inf
        margin = c - cfg.robot_radius_m
        if margin < cfg.cost_scaling_dist:
            v *= max(cfg.cost_scaling_gain * margin / cfg.cost_scaling_dist, 0.0)
        v = max(v, min(cfg.regulated_linear_scaling_min_speed, self.max_speed))
        # approach: slow down over the last stretch of the path
        if remaining < cfg.approach_velocity_scaling_dist:
            v = min(v, max(self.max_speed * remaining / cfg.approach_velocity_scaling_dist, cfg.min_approach_linear_velocity))
        if dist < 1e-6:
            self.last = {"v": 0.0, "carrot": carrot}
            return np.array([0.0, 0.0, wz])
        u = to / dist
        if remaining < look:  # at the end aim at the goal itself, at most as fast as it can stop there
            v = min(v, max(remaining / 0.5, cfg.min_approach_linear_velocity))
        vw = u * v
        c_, s_ = math.cos(yaw), math.sin(yaw)
        vx, vy = c_ * vw[0] + s_ * vw[1], -s_ * vw[0] + c_ * vw[1]
        self.last = {"v": v, "carrot": carrot, "closest": i, "remaining_m": remaining, "clearance_m": c}
        return np.array([vx, vy, wz])


def limit_command(twist: np.ndarray, max_speed_mps: float, max_yaw_rate_rad_s: float) -> np.ndarray:
    """(vx, vy, wz) with |(vx, vy)| <= max_speed and |wz| <= max_yaw_rate (direction kept)."""
    t = np.asarray(twist, dtype=float).copy()
    s = float(np.hypot(t[0], t[1]))
    if s > max_speed_mps > 0:
        t[:2] *= max_speed_mps / s
    t[2] = float(np.clip(t[2], -max_yaw_rate_rad_s, max_yaw_rate_rad_s))
    return t
