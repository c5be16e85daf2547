"""Score one set of gait parameters in the twin: speed, cost of transport, stability (one sweep trial).

The gait runs through spider/GaitTune-v0 with zero residuals, so it takes the robot's servo path.
After ``warmup_s`` (start-up and speed-up), over ``duration_s``:

    speed_mps   = distance along the target heading / duration
    cot         = servo mechanical work sum |tau w| dt / (m g distance)     (inf if distance <= 0)
    max_tilt_deg = largest |roll| or |pitch|;  min_height_m = lowest body height;  fell = terminated
    score       = speed_mps / (1 + cot) * max(0, 1 - max_tilt_deg / tilt_limit_deg), 0 if fell
"""

from __future__ import annotations

from typing import Any

import numpy as np

GRAVITY_MPS2 = 9.81


def gait_score(speed_mps: float, cot: float, max_tilt_deg: float, fell: bool, tilt_limit_deg: float = 20.0) -> float:
    """One number to rank gaits: fast, cheap and level is good; a fall scores 0."""
    if fell or not np.isfinite(cot) or speed_mps <= 0:
        return 0.0
    return float(speed_mps / (1.0 + cot) * max(0.0, 1.0 - max_tilt_deg / tilt_limit_deg))


def evaluate_gait(
    pattern: str,
    cycle_time_s: float,
    duty_factor: float,
    step_height_m: float,
    command_vx_mps: float = 0.1,
    duration_s: float = 6.0,
    warmup_s: float = 1.0,
    seed: int = 0,
    description: Any = None,
    world: Any = None,
    tilt_limit_deg: float = 20.0,
) -> dict[str, Any]:
    """Walk the gait forward and measure it; returns the parameters and the metrics as one flat dict."""
    from spider_sim.envs.gait_tune import GaitTuneEnv

    env = GaitTuneEnv(
        action_mode="params", command_vx_mps=command_vx_mps, pattern=pattern, cycle_time_s=cycle_time_s,
        duty_factor=duty_factor, step_height_m=step_height_m, description=description, world=world,
    )
    zero = np.zeros(env.action_dim)
    _, info = env.reset(seed=seed)
    warmup_steps, steps = int(round(warmup_s / env.dt)), int(round(duration_s / env.dt))
    fell, work_j, tilt, height = False, 0.0, 0.0, np.inf
    x0 = info
    for k in range(warmup_steps + steps):
        if k == warmup_steps:
            x0 = info
        _, _, terminated, _, info = env.step(zero)
        if k >= warmup_steps:
            work_j += info["work_j"]
            tilt = max(tilt, abs(info["roll"]), abs(info["pitch"]))
            height = min(height, info["z_position"])
        if terminated:
            fell = True
            break
    h = env.target_heading_rad
    distance = (info["x_position"] - x0["x_position"]) * np.cos(h) + (info["y_position"] - x0["y_position"]) * np.sin(h)
    mass_kg = env.desc.total_mass_kg
    env.close()
    speed = float(distance / duration_s)
    cot = float(work_j / (mass_kg * GRAVITY_MPS2 * distance)) if distance > 1e-6 else float("inf")
    tilt_deg = float(np.rad2deg(tilt))
    return {
        "pattern": pattern,
        "cycle_time_s": float(cycle_time_s),
        "duty_factor": float(duty_factor),
        "step_height_m": float(step_height_m),
        "command_vx_mps": float(command_vx_mps),
        "speed_mps": speed,
        "speed_error": abs(speed - command_vx_mps) / command_vx_mps if command_vx_mps else float("nan"),
        "cot": cot,
        "mean_power_w": float(work_j / duration_s),
        "max_tilt_deg": tilt_deg,
        "min_height_m": float(height),
        "fell": bool(fell),
        "score": gait_score(speed, cot, tilt_deg, fell, tilt_limit_deg),
    }


# ---- one repertoire evaluation (MAP-Elites): the twin's physics only ----------------------------------------
HEADING_PENALTY_M_PER_RAD = 2.0  # performance loses this much speed [m/s] per rad/s of mean turn rate: 6 deg/m at 0.2 m/s costs 21 %
_ROBOTS: dict[Any, Any] = {}  # description id -> SimRobot, one per process: built once, reset per evaluation


def _robot_for(description: Any) -> Any:
    from spider_sim.robot import SimRobot

    key = id(description) if description is not None else None
    robot = _ROBOTS.get(key)
    if robot is None:
        robot = _ROBOTS[key] = SimRobot(world=None, seed=0, description=description, lidar=False)
    return robot


def _drive(robot: Any, engine: Any, command: Any, duration_s: float, on_tick: Any = None, until: Any = None) -> None:
    """Tick engine -> robot at the control rate for ``duration_s`` (``command`` on the first tick), as the loop does."""
    from spider.robot.hal import TICK_S

    t0 = robot.now()
    for k in range(int(round(duration_s / TICK_S))):
        robot.command_joints(engine.step(command if k == 0 else None, TICK_S))
        robot.sleep_until(t0 + (k + 1) * TICK_S)
        if on_tick is not None:
            on_tick(k)
        if until is not None and until():
            break


def walk_performance(forward_m: float, turn_rad: float, duration_s: float, fell: bool) -> float:
    """Straight forward speed with a penalty for turning: v - k |yaw rate|; a fall scores -inf (never an elite)."""
    if fell:
        return float("-inf")
    return float(forward_m / duration_s - HEADING_PENALTY_M_PER_RAD * abs(turn_rad) / duration_s)


def evaluate_gait_settings(
    gait: dict[str, Any],
    description: Any = None,
    faults: Any = (),
    command_vx_mps: float = 0.2,
    duration_s: float = 3.0,
    warmup_s: float = 1.0,
    settle_s: float = 0.4,
) -> dict[str, Any]:
    """Walk one ``gait:`` mapping (merged over the description's) forward on a flat floor, no lidar, and measure it.

    The cheapest honest trial for a repertoire: the robot is built once per process and reset;
    ``faults`` (entries as in the description) are switched on at the reset. Over ``duration_s``
    after ``warmup_s`` of walking (ground truth, the twin's own):

        forward_m   displacement along the heading at the window's start;  turn_rad  yaw change
        contact     (8,) fraction of the window each foot touched the floor (Cully's leg-contact descriptor)
        performance walk_performance(forward_m, turn_rad, duration_s, fell)
    """
    from gait import commands as cmd
    from gait.engine import GaitEngine
    from gait.params import gait_params_from, merge_gait_settings
    from spider.robot.fall import fell as fell_of
    from spider.robot.hal import TICK_S as DT

    desc = description
    robot = _robot_for(desc)
    desc = robot.description
    params = gait_params_from(merge_gait_settings(desc.gait_defaults, gait), desc.stance_foot_radius_m, desc.stance_body_height_m,
                              desc.foot_radius_m)
    engine = GaitEngine(desc.geometry(), params)
    robot.reset(0, faults=faults)
    robot.command_joints(engine.q)
    robot.set_servo_power(True)
    _drive(robot, engine, None, settle_s)
    _drive(robot, engine, cmd.Walk(float(command_vx_mps)), warmup_s)
    x0, y0, yaw0 = robot.true_pose()
    n = int(round(duration_s / DT))
    contacts = np.zeros(8)
    heights, rpys = np.empty(n), np.empty((n, 3))
    yaw_prev, turn = yaw0, 0.0
    k_done = 0

    def sample(k: int) -> None:
        nonlocal yaw_prev, turn, k_done
        contacts[:] += robot.foot_contacts()
        heights[k], rpys[k] = robot.body_height(), robot.body_rpy()
        yaw = robot.true_pose()[2]
        turn += (yaw - yaw_prev + np.pi) % (2 * np.pi) - np.pi
        yaw_prev = yaw
        k_done = k + 1

    _drive(robot, engine, None, duration_s, on_tick=sample,
          until=lambda: heights[k_done - 1] < 0.03 if k_done else False)
    x1, y1, _ = robot.true_pose()
    fell = fell_of(heights[:k_done], rpys[:k_done]) or k_done < n
    forward = (x1 - x0) * np.cos(yaw0) + (y1 - y0) * np.sin(yaw0)
    return {
        "forward_m": float(forward),
        "speed_mps": float(forward / duration_s),
        "turn_rad": float(turn),
        "drift_deg_per_m": float(np.degrees(turn) / max(float(np.hypot(x1 - x0, y1 - y0)), 1e-6)),
        "contact": (contacts / max(k_done, 1)).tolist(),
        "fell": bool(fell),
        "performance": walk_performance(float(forward), float(turn), duration_s, bool(fell)),
    }
