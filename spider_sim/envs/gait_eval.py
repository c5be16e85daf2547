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
