"""Gait engine parameters: one dataclass, built from the description's ``gait:`` section by a factory.

The gait layer never sees the description object: the factory takes plain values.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from gait.phase import PATTERNS, pattern


def _default_timing() -> dict[str, tuple[float, float]]:
    return {name: (p.cycle_time_s, p.duty_factor) for name, p in PATTERNS.items()}


@dataclass
class GaitParams:
    """Everything the engine needs; units in the names."""

    stance_foot_radius_m: float = 0.150  # neutral foot distance from the coxa axis
    body_height_m: float = 0.110  # nominal height of the coxa axes above ground
    foot_ball_m: float = 0.012  # foot sphere radius
    pattern: str = "tetrapod"
    timing: dict[str, tuple[float, float]] = field(default_factory=_default_timing)  # name -> (cycle_time_s, duty)
    step_height_m: float = 0.04
    swing_end_velocity_frac: float = 1.0  # swing starts/ends at this fraction of the stance foot velocity (1: no scuff)
    max_speed_mps: float = 0.30  # |(vx, vy)| limit
    max_yaw_rate_rad_s: float = 1.0
    max_accel_mps2: float = 0.5
    max_yaw_accel_rad_s2: float = 2.0
    max_stride_m: float = 0.14  # longest stance stroke of any foot (reach: +-0.07 m keeps 13 deg from the limits)
    max_swing_speed_mps: float = 0.26  # mean foot speed over the body in swing (the servos' no-load speed bounds it)
    height_rate_mps: float = 0.06  # posture height slew (also the stand-up speed)
    lean_rate_rad_s: float = 0.5
    lying_height_m: float = 0.025  # coxa-axis height with the body lying on the floor
    leg_speed_mps: float = 0.15  # single-leg foot slew
    joint_speed_rad_s: float = 2.0  # single-leg joint slew
    settle_tol_m: float = 0.002  # a stopping foot this close to neutral stays down
    odom_sigma_xy_per_sqrt_m: float = 0.05
    odom_sigma_yaw_per_sqrt_m: float = 0.05
    odom_sigma_yaw_per_sqrt_rad: float = 0.1

    def cycle(self, name: str) -> tuple[float, float]:
        """(cycle_time_s, duty_factor) of the named pattern."""
        pattern(name)
        return self.timing[name]


_SCALARS = {f.name for f in fields(GaitParams)} - {"timing", "stance_foot_radius_m", "body_height_m", "foot_ball_m"}
_KEYS = sorted(_SCALARS | {"cycle_time_s", "duty_factor", "patterns"})


def gait_params_from(
    desc_gait_defaults: dict[str, Any], stance_foot_radius_m: float, body_height_m: float, foot_ball_m: float
) -> GaitParams:
    """GaitParams from the description's ``gait:`` mapping plus the stance values.

    ``cycle_time_s`` and ``duty_factor`` apply to the default ``pattern``; a ``patterns:`` mapping
    (name -> {cycle_time_s, duty_factor}) sets any pattern's timing.
    """
    raw = dict(desc_gait_defaults or {})
    unknown = sorted(set(raw) - set(_KEYS))
    if unknown:
        raise ValueError(f"unknown gait setting(s) {', '.join(unknown)}; valid: {', '.join(_KEYS)}")
    params = GaitParams(
        stance_foot_radius_m=float(stance_foot_radius_m), body_height_m=float(body_height_m), foot_ball_m=float(foot_ball_m)
    )
    for key in _SCALARS & set(raw):
        setattr(params, key, str(raw[key]) if key == "pattern" else float(raw[key]))
    pattern(params.pattern)
    timing = dict(params.timing)
    for name, entry in dict(raw.get("patterns", {}) or {}).items():
        pattern(name)
        old = timing[name]
        timing[name] = (float(entry.get("cycle_time_s", old[0])), float(entry.get("duty_factor", old[1])))
    old = timing[params.pattern]
    timing[params.pattern] = (float(raw.get("cycle_time_s", old[0])), float(raw.get("duty_factor", old[1])))
    for name, (cycle_s, duty) in timing.items():
        if not (cycle_s > 0 and 0 < duty < 1):
            raise ValueError(f"gait timing of '{name}': need cycle_time_s > 0 and 0 < duty_factor < 1, got {cycle_s}, {duty}")
    params.timing = timing
    return params
