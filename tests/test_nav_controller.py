"""Controller: within the gait's limits, slows on approach and near obstacles, converges on a path; goal checker."""

import math

import numpy as np

from nav.controller import ControllerConfig, GoalChecker, GoalCheckerConfig, PurePursuit, limit_command
from nav.planner import densify


def line(x1=4.0):
    return densify(np.array([[0.0, 0.0], [x1, 0.0]]), 0.05)


def simulate(ctrl, pose, steps, goal_yaw=None, dt=0.02):
    """Integrate the commanded twist exactly (a perfect omnidirectional base)."""
    out = []
    speed = 0.0
    for _ in range(steps):
        vx, vy, wz = ctrl.compute(pose, goal_yaw, speed)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pose = pose + dt * np.array([c * vx - s * vy, s * vx + c * vy, wz])
        speed = math.hypot(vx, vy)
        out.append((pose.copy(), np.array([vx, vy, wz])))
    return out


def test_commands_stay_within_the_gait_limits():
    ctrl = PurePursuit(ControllerConfig(desired_linear_vel=0.5, max_yaw_rate=2.0), max_speed_mps=0.27, max_yaw_rate_rad_s=1.0)
    ctrl.set_path(line(), hold_yaw=None)
    rng = np.random.default_rng(0)
    for _ in range(200):
        pose = np.array([rng.uniform(-1, 4), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi)])
        v = ctrl.compute(pose, goal_yaw=rng.uniform(-np.pi, np.pi), speed_now=rng.uniform(0, 0.3))
        assert math.hypot(v[0], v[1]) <= 0.27 + 1e-9 and abs(v[2]) <= 1.0 + 1e-9
    lim = limit_command(np.array([1.0, 1.0, -3.0]), 0.2, 0.5)
    assert math.hypot(*lim[:2]) == 0.2 * (1 + 1e-12) or abs(math.hypot(*lim[:2]) - 0.2) < 1e-12
    assert lim[2] == -0.5 and lim[0] == lim[1]


def test_follows_a_line_from_an_offset_slows_down_and_ends_at_the_goal():
    ctrl = PurePursuit(ControllerConfig(), max_speed_mps=0.25)
    ctrl.set_path(line(), hold_yaw=0.0)
    trace = simulate(ctrl, np.array([0.0, 0.3, 0.5]), 1500, goal_yaw=None)
    poses = np.array([p for p, _ in trace])
    speeds = np.array([math.hypot(v[0], v[1]) for _, v in trace])
    assert abs(poses[-1, 0] - 4.0) < 0.05 and abs(poses[-1, 1]) < 0.03
    mid = poses[:, 0] > 1.5
    assert np.abs(poses[mid & (poses[:, 0] < 3.0), 1]).max() < 0.03  # converged onto the line
    assert speeds.max() <= 0.25 + 1e-9 and speeds[mid & (poses[:, 0] < 3.0)].min() > 0.2  # cruising
    near = np.hypot(poses[:, 0] - 4.0, poses[:, 1]) < 0.2
    assert speeds[near].max() < 0.12  # slows on approach
    assert abs(poses[-1, 2]) < 0.05  # held its heading (0)


def test_slows_where_the_path_passes_close_to_obstacles():
    cfg = ControllerConfig(robot_radius_m=0.3, cost_scaling_dist=0.25)
    ctrl = PurePursuit(cfg, max_speed_mps=0.25)
    path = line()
    clearance = np.full(len(path), 1.0)
    clearance[(path[:, 0] > 1.5) & (path[:, 0] < 2.5)] = 0.35  # 5 cm of margin there
    ctrl.set_path(path, clearance)
    trace = simulate(ctrl, np.array([0.0, 0.0, 0.0]), 1200)
    poses = np.array([p for p, _ in trace])
    speeds = np.array([math.hypot(v[0], v[1]) for _, v in trace])
    tight = (poses[:, 0] > 1.7) & (poses[:, 0] < 2.3)
    open_ = (poses[:, 0] > 0.8) & (poses[:, 0] < 1.0)
    assert speeds[tight].max() < 0.5 * speeds[open_].min()


def test_turns_to_the_goal_yaw_and_goal_checker_is_stateful():
    ctrl = PurePursuit(ControllerConfig(), max_speed_mps=0.25)
    ctrl.set_path(line(1.0))
    trace = simulate(ctrl, np.array([0.0, 0.0, 0.0]), 800, goal_yaw=2.0)
    assert abs(trace[-1][0][2] - 2.0) < 0.05
    gc = GoalChecker(GoalCheckerConfig(xy_goal_tolerance=0.1, yaw_goal_tolerance=0.1))
    goal = np.array([1.0, 0.0])
    assert not gc.check(np.array([0.5, 0.0, 0.0]), goal, None)
    assert not gc.check(np.array([0.95, 0.0, 0.0]), goal, 1.0)  # xy in, yaw not
    assert gc.xy_reached
    assert not gc.check(np.array([1.15, 0.0, 0.5]), goal, 1.0)  # drifted out in xy: still xy-reached (stateful), yaw out
    assert gc.check(np.array([1.15, 0.0, 0.95]), goal, 1.0)
    gc.reset()
    assert not gc.check(np.array([1.15, 0.0, 0.95]), goal, 1.0)
