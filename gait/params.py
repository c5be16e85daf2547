"""Gait engine parameters: one dataclass, built from the description's ``gait:`` section by a factory.

The gait layer never sees the description object: the factory takes plain values.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields
from typing import Any

from gait.commands import LEG_NAMES
from gait.phase import CUSTOM, PATTERNS, pattern


def _default_timing() -> dict[str, tuple[float, float]]:
    return {name: (p.cycle_time_s, p.duty_factor) for name, p in PATTERNS.items()}


@dataclass(frozen=True)
class CustomGait:
    """The "custom" pattern: every leg's own rhythm, stride and placement (what a gait repertoire searches).

    Per leg (L1..R4): ``offsets`` phase offsets in [0, 1), ``duty`` stance fraction in (0, 1),
    ``stride_scale`` the leg's stance stroke as a multiple of the body's motion (1: no slip; != 1 pushes
    harder or softer on that side, which turns the body open loop, the way a damaged robot needs),
    ``radius_offset_m`` / ``angle_offset_deg`` its neutral foot moved out from and around its coxa axis.
    ``body_shift_m`` (x, y) holds the body off centre over the feet while walking.
    """

    offsets: tuple[float, ...] = (0.0,) * 8
    duty: tuple[float, ...] = (0.5,) * 8
    stride_scale: tuple[float, ...] = (1.0,) * 8
    radius_offset_m: tuple[float, ...] = (0.0,) * 8
    angle_offset_deg: tuple[float, ...] = (0.0,) * 8
    body_shift_m: tuple[float, float] = (0.0, 0.0)

    @property
    def mean_duty(self) -> float:
        return float(sum(self.duty) / len(self.duty))


CUSTOM_KEYS = ("offsets", "duty", "stride_scale", "radius_offset_m", "angle_offset_deg", "body_shift_m", "body_height_m")
_CUSTOM_RANGES = {  # key -> (lowest, highest) accepted
    "offsets": (0.0, 1.0), "duty": (0.05, 0.95), "stride_scale": (0.0, 2.0), "radius_offset_m": (-0.05, 0.05),
    "angle_offset_deg": (-30.0, 30.0), "body_shift_m": (-0.05, 0.05),
}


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
    lost_legs: tuple[int, ...] = ()  # legs (0..7) folded and never put down; the rest walk re-phased (gait/lost_legs.py)
    dragging_legs: tuple[int, ...] = ()  # lost legs that cannot be lifted (femur limp): trailed, coxa along the walk
    max_body_shift_m: float = 0.05  # body shift limit in x and y that keeps the CoM in the support polygon
    body_shift_speed_mps: float = 0.10  # how fast the body shift may move
    fault_min_margin_m: float = 0.015  # a re-phased pattern must keep this planned margin, also at its full forward stride
    fault_swing_time_s: float = 0.25  # each foot's swing in a re-phased pattern (fewer legs: shorter, faster swings)
    fault_max_swing_speed_mps: float = 0.50  # the swing-speed limit of a re-phased pattern (the servos' speed, not the tuned 0.26)
    custom: CustomGait | None = None  # the "custom" pattern's per-leg settings (gait: custom: ...), None: no custom pattern
    heading_trim: float = 0.0  # left/right stance stroke overlay on any pattern: left x (1 - t), right x (1 + t); > 0 turns left

    def cycle(self, name: str) -> tuple[float, float]:
        """(cycle_time_s, duty_factor) of the named pattern (the custom one's duty: its legs' mean)."""
        if name == CUSTOM and self.custom is not None:
            return self.timing.get(CUSTOM, (1.0, self.custom.mean_duty))
        pattern(name)
        return self.timing[name]


_SCALARS = {f.name for f in fields(GaitParams)} - {"timing", "stance_foot_radius_m", "body_height_m", "foot_ball_m", "pattern",
                                                   "lost_legs", "custom", "heading_trim", "dragging_legs"}
_KEYS = sorted(_SCALARS | {"pattern", "cycle_time_s", "duty_factor", "patterns", "lost_legs", "custom", "heading_trim",
                           "dragging_legs"})
MAX_HEADING_TRIM = 0.3  # |heading_trim| accepted: beyond it the slipping feet cost more speed than the turn is worth
_NONNEGATIVE = {"odom_sigma_xy_per_sqrt_m", "odom_sigma_yaw_per_sqrt_m", "odom_sigma_yaw_per_sqrt_rad", "swing_end_velocity_frac",
                "step_height_m"}  # may be 0; every other number must be > 0


def _number(key: str, value: Any, lo_open: bool = True) -> float:
    """A finite number for setting ``key`` (> 0, or >= 0 when not ``lo_open``); ValueError naming the key."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"gait setting '{key}' must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (v <= 0 if lo_open else v < 0):
        raise ValueError(f"gait setting '{key}' must be a finite number {'>' if lo_open else '>='} 0, got {value!r}")
    return v


def _timing(key: str, cycle_s: Any, duty: Any) -> tuple[float, float]:
    c = _number(f"{key}cycle_time_s", cycle_s)
    d = _number(f"{key}duty_factor", duty)
    if not d < 1:
        raise ValueError(f"gait setting '{key}duty_factor' must be in (0, 1), got {duty!r}")
    return c, d


def gait_params_from(
    desc_gait_defaults: dict[str, Any], stance_foot_radius_m: float, body_height_m: float, foot_ball_m: float
) -> GaitParams:
    """GaitParams from the description's ``gait:`` mapping plus the stance values.

    ``cycle_time_s`` and ``duty_factor`` apply to the default ``pattern``; a ``patterns:`` mapping
    (name -> {cycle_time_s, duty_factor}) sets any pattern's timing; ``lost_legs`` lists leg names
    (L1..L4, R1..R4 as in the servo_map) the gait folds and walks without. Every setting is checked:
    an unknown key, a value of the wrong type or out of range raises ValueError naming the key
    (the description loader turns it into a ConfigError naming the file).
    """
    if not isinstance(desc_gait_defaults or {}, dict):
        raise ValueError(f"the gait section must be a mapping of settings, got {desc_gait_defaults!r}")
    raw = dict(desc_gait_defaults or {})
    unknown = sorted(set(raw) - set(_KEYS))
    if unknown:
        raise ValueError(f"unknown gait setting(s) {', '.join(unknown)}; valid: {', '.join(_KEYS)}")
    params = GaitParams(
        stance_foot_radius_m=float(stance_foot_radius_m), body_height_m=float(body_height_m), foot_ball_m=float(foot_ball_m)
    )
    for key in sorted(_SCALARS & set(raw)):
        setattr(params, key, _number(key, raw[key], lo_open=key not in _NONNEGATIVE))
    if "custom" in raw:
        params.custom, height = _custom(raw["custom"])
        if height is not None:
            params.body_height_m = height
    if "pattern" in raw:
        if not isinstance(raw["pattern"], str):
            raise ValueError(f"gait setting 'pattern' must be a pattern name ({', '.join(PATTERNS)}), got {raw['pattern']!r}")
        params.pattern = raw["pattern"]
    if params.pattern == CUSTOM:
        if params.custom is None:
            raise ValueError("gait setting 'pattern: custom' needs a 'custom:' mapping (offsets, duty, ... per leg)")
        c = params.custom
        params.timing = {**params.timing, CUSTOM: _timing("", raw.get("cycle_time_s", 1.0), c.mean_duty)}
        if "duty_factor" in raw:
            raise ValueError("gait setting 'duty_factor' does not apply to the custom pattern: give custom.duty per leg")
    else:
        try:
            pattern(params.pattern)
        except ValueError as exc:
            raise ValueError(f"gait setting 'pattern': {exc}") from None
    timing = dict(params.timing)
    entries = raw.get("patterns", {}) or {}
    if not isinstance(entries, dict):
        raise ValueError(f"gait setting 'patterns' must map pattern names to {{cycle_time_s, duty_factor}}, got {entries!r}")
    for name, entry in entries.items():
        if name not in PATTERNS:
            raise ValueError(f"gait setting 'patterns.{name}': unknown gait pattern '{name}'; choose one of: {', '.join(PATTERNS)}")
        if not isinstance(entry, dict) or set(entry) - {"cycle_time_s", "duty_factor"}:
            raise ValueError(f"gait setting 'patterns.{name}' must be a mapping with cycle_time_s and/or duty_factor, got {entry!r}")
        old = timing[name]
        timing[name] = _timing(f"patterns.{name}.", entry.get("cycle_time_s", old[0]), entry.get("duty_factor", old[1]))
    if params.pattern != CUSTOM:
        old = timing[params.pattern]
        timing[params.pattern] = _timing("", raw.get("cycle_time_s", old[0]), raw.get("duty_factor", old[1]))
    params.timing = timing
    if "lost_legs" in raw:
        params.lost_legs = _lost_legs(raw["lost_legs"])
    if "dragging_legs" in raw:  # a leg that drags is lost too: it never supports
        params.dragging_legs = _lost_legs(raw["dragging_legs"], "dragging_legs")
        params.lost_legs = _lost_legs([LEG_NAMES[i] for i in sorted(set(params.lost_legs) | set(params.dragging_legs))])
    if "heading_trim" in raw:
        params.heading_trim = _heading_trim(raw["heading_trim"])
    return params


def _heading_trim(value: Any) -> float:
    """``heading_trim: t`` -> t in [-MAX_HEADING_TRIM, MAX_HEADING_TRIM]; ValueError naming the setting."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)) \
            or abs(float(value)) > MAX_HEADING_TRIM:
        raise ValueError(f"gait setting 'heading_trim' must be a number in [-{MAX_HEADING_TRIM:g}, {MAX_HEADING_TRIM:g}], got {value!r}")
    return float(value)


def _lost_legs(value: Any, key: str = "lost_legs") -> tuple[int, ...]:
    """``lost_legs: [L3, R2]`` -> sorted leg indices; ValueError naming the bad entry (names as in the servo_map)."""
    if value is None:
        return ()
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"gait setting '{key}' must be a list of leg names ({' '.join(LEG_NAMES)}), got {value!r}")
    legs = []
    for entry in value:
        if not isinstance(entry, str) or entry.strip().upper() not in LEG_NAMES:
            raise ValueError(f"gait setting '{key}': unknown leg {entry!r}; legs are {' '.join(LEG_NAMES)}")
        legs.append(LEG_NAMES.index(entry.strip().upper()))
    if len(set(legs)) != len(legs):
        raise ValueError(f"gait setting '{key}' names a leg twice: {value!r}")
    if len(legs) > 3:
        raise ValueError(f"gait setting '{key}': at most 3 legs can be lost (a statically stable gait needs 5), got {value!r}")
    return tuple(sorted(legs))


def _custom(value: Any) -> tuple[CustomGait, float | None]:
    """``custom: {offsets: [8], duty: [8], ...}`` -> (CustomGait, body_height_m or None); ValueError naming the key."""
    if not isinstance(value, dict):
        raise ValueError(f"gait setting 'custom' must be a mapping of {', '.join(CUSTOM_KEYS)}, got {value!r}")
    unknown = sorted(set(value) - set(CUSTOM_KEYS))
    if unknown:
        raise ValueError(f"unknown gait setting(s) custom.{', custom.'.join(unknown)}; valid: {', '.join(CUSTOM_KEYS)}")
    out: dict[str, tuple[float, ...]] = {}
    for key, (lo, hi) in _CUSTOM_RANGES.items():
        if key not in value:
            continue
        n = 2 if key == "body_shift_m" else 8
        entry = value[key]
        if not isinstance(entry, (list, tuple)) or len(entry) != n:
            raise ValueError(f"gait setting 'custom.{key}' must be a list of {n} numbers, got {entry!r}")
        nums = []
        for v in entry:
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(float(v)) or not lo <= float(v) <= hi:
                raise ValueError(f"gait setting 'custom.{key}' entries must be numbers in [{lo:g}, {hi:g}], got {v!r}")
            nums.append(float(v))
        out[key] = tuple(nums)
    if "offsets" in out:
        out["offsets"] = tuple(v % 1.0 for v in out["offsets"])
    height = _number("custom.body_height_m", value["body_height_m"]) if "body_height_m" in value else None
    return CustomGait(**out), height


def merge_gait_settings(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``override`` (a ``gait:`` mapping) over ``base`` (the description's); when it changes the pattern, the base's
    top-level cycle_time_s / duty_factor move under ``patterns:`` to the pattern they belong to."""
    raw = dict(base or {})
    own = raw.get("pattern", "tetrapod")
    chosen = override.get("pattern", own)
    if chosen != own:
        timing = {k: raw.pop(k) for k in ("cycle_time_s", "duty_factor") if k in raw}
        if own != CUSTOM and timing:
            patterns = {name: dict(v) for name, v in dict(raw.get("patterns") or {}).items()}
            patterns[own] = {**patterns.get(own, {}), **timing}
            raw["patterns"] = patterns
        if own == CUSTOM:
            raw.pop("custom", None)
    raw.update(override)
    return raw
