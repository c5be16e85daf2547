"""The station's one message schema: ``[type, payload]`` JSON text frames, both ways.

Browser -> server messages are checked here before anything acts on them: unknown type, missing
or extra field, wrong type, NaN/inf, a number outside its range, a frame over ``MAX_MESSAGE_BYTES``
or a binary frame -> ``Rejected`` with a reason the page shows; nothing of it is passed on.
Ranges come from the robot (gait speed limits, joint limits), so a page cannot ask for more than
the robot can do. JSON rather than msgpack: the browser reads it natively (no JS library to ship)
and the big data (map, debug grids) goes as PNG, which is where the bytes are.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

MAX_MESSAGE_BYTES = 4096  # larger frames are rejected by the app (the transport closes at TRANSPORT_MAX_BYTES)
TRANSPORT_MAX_BYTES = 64 * 1024  # uvicorn/websockets close the socket (code 1009) beyond this
PATTERN_NAMES = ("tetrapod", "ripple", "wave")
ALARM_KINDS = ("damage", "slip", "collision")  # the shadow twin's alarm kinds (spider/twin/alarm.py)


class Rejected(ValueError):
    """A browser message that is not acted on; ``kind`` is the counter it goes to."""

    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(reason)
        self.kind, self.reason = kind, reason


@dataclass(frozen=True)
class Limits:
    """What a browser may ask for: the robot's own limits (SI units)."""

    max_speed_mps: float
    max_yaw_rate_rad_s: float
    joint_lower_rad: np.ndarray  # (8, 3)
    joint_upper_rad: np.ndarray  # (8, 3)
    height_min_m: float
    height_max_m: float
    max_lean_rad: float = math.radians(15.0)
    foot_box_m: float = 0.5  # |x|, |y|, |z| of a foot target in the body frame
    world_box_m: float = 1000.0  # |x|, |y| of goals and poses
    lidar_rate_hz: tuple[float, float] = (1.0, 15.0)


def _num(payload: dict, key: str, lo: float, hi: float) -> float:
    v = payload[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise Rejected("wrong_type", f"{key} must be a number, got {type(v).__name__}")
    v = float(v)
    if not math.isfinite(v):
        raise Rejected("not_finite", f"{key} is {v}")
    if not lo - 1e-9 <= v <= hi + 1e-9:
        raise Rejected("out_of_range", f"{key}={v:g} outside [{lo:g}, {hi:g}]")
    return v


def _bool(payload: dict, key: str) -> bool:
    v = payload[key]
    if not isinstance(v, bool):
        raise Rejected("wrong_type", f"{key} must be true or false, got {type(v).__name__}")
    return v


def _int(payload: dict, key: str, lo: int, hi: int) -> int:
    v = payload[key]
    if isinstance(v, bool) or not isinstance(v, int):
        raise Rejected("wrong_type", f"{key} must be an integer, got {type(v).__name__}")
    if not lo <= v <= hi:
        raise Rejected("out_of_range", f"{key}={v} outside [{lo}, {hi}]")
    return v


def _vec(payload: dict, key: str, n: int) -> list:
    v = payload[key]
    if not isinstance(v, list) or len(v) != n:
        raise Rejected("wrong_type", f"{key} must be a list of {n} numbers")
    return v


# type -> (required fields, optional fields)
FIELDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "ping": ((), ()),
    "take_control": ((), ()),
    "walk": (("vx", "vy", "wz"), ()),
    "stop": ((), ()),
    "power": (("on",), ()),
    "pattern": (("name",), ()),
    "posture": (("height_m", "roll", "pitch"), ()),
    "leg_foot": (("leg", "xyz"), ()),
    "leg_joints": (("leg", "q"), ()),
    "mapping": (("on",), ()),
    "lidar_mode": (("rate_hz", "sector"), ()),
    "goal": (("x", "y"), ("yaw",)),
    "cancel_goal": ((), ()),
    "drive_settings": (("speed_mps", "turn_rad_s"), ()),
    "set_pose": (("x", "y", "yaw"), ()),
    "global_localize": ((), ()),
    "save_map": ((), ()),
    "adapt": ((), ()),  # start the adaptation (spider/station/adapt_runner.py); the drive's Stop ends it
    "leg_lost": (("leg", "lost"), ()),  # lost: true -> LegLost(leg), false -> LegRestored(leg)
    "ack_alarm": (("t_s", "kind"), ()),  # the twin's alarm in force, named by its time and kind
}


def decode(raw: str | bytes | None, limits: Limits) -> tuple[str, dict]:
    """One browser frame -> (type, checked payload with plain Python values) or ``Rejected``."""
    if not isinstance(raw, str):
        raise Rejected("binary", "binary frames are not part of the protocol")
    if len(raw) > MAX_MESSAGE_BYTES:
        raise Rejected("oversized", f"message of {len(raw)} bytes > {MAX_MESSAGE_BYTES}")
    try:
        msg = json.loads(raw, parse_constant=lambda c: float("nan"))
    except (ValueError, RecursionError) as exc:
        raise Rejected("not_json", f"not JSON: {str(exc)[:60]}") from None
    if not (isinstance(msg, list) and len(msg) == 2 and isinstance(msg[0], str) and isinstance(msg[1], dict)):
        raise Rejected("wrong_shape", "a message is [type, {payload}]")
    kind, payload = msg
    if kind not in FIELDS:
        raise Rejected("unknown_type", f"unknown message type {kind[:40]!r}")
    required, optional = FIELDS[kind]
    missing = [k for k in required if k not in payload]
    if missing:
        raise Rejected("missing_field", f"{kind}: missing {', '.join(missing)}")
    extra = [k for k in payload if k not in required and k not in optional]
    if extra:
        raise Rejected("unknown_field", f"{kind}: unknown field {str(extra[0])[:40]!r}")
    return kind, _check(kind, payload, limits)


def _check(kind: str, p: dict, lim: Limits) -> dict:
    if kind == "walk":
        out = {"vx": _num(p, "vx", -lim.max_speed_mps, lim.max_speed_mps), "vy": _num(p, "vy", -lim.max_speed_mps, lim.max_speed_mps),
               "wz": _num(p, "wz", -lim.max_yaw_rate_rad_s, lim.max_yaw_rate_rad_s)}
        if math.hypot(out["vx"], out["vy"]) > lim.max_speed_mps + 1e-9:
            raise Rejected("out_of_range", f"speed {math.hypot(out['vx'], out['vy']):.3f} m/s > {lim.max_speed_mps:g}")
        return out
    if kind == "drive_settings":  # the speeds the drive buttons and keys use (kept by the server for every page)
        return {"speed_mps": _num(p, "speed_mps", 0.0, lim.max_speed_mps), "turn_rad_s": _num(p, "turn_rad_s", 0.0, lim.max_yaw_rate_rad_s)}
    if kind in ("power", "mapping"):
        return {"on": _bool(p, "on")}
    if kind == "pattern":
        if p["name"] not in PATTERN_NAMES:
            raise Rejected("out_of_range", f"pattern must be one of {', '.join(PATTERN_NAMES)}")
        return {"name": p["name"]}
    if kind == "posture":
        return {"height_m": _num(p, "height_m", lim.height_min_m, lim.height_max_m),
                "roll": _num(p, "roll", -lim.max_lean_rad, lim.max_lean_rad), "pitch": _num(p, "pitch", -lim.max_lean_rad, lim.max_lean_rad)}
    if kind == "leg_foot":
        leg = _int(p, "leg", 0, 7)
        xyz = _vec(p, "xyz", 3)
        b = lim.foot_box_m
        return {"leg": leg, "xyz": tuple(_num({"xyz": v}, "xyz", -b, b) for v in xyz)}
    if kind == "leg_joints":
        leg = _int(p, "leg", 0, 7)
        q = _vec(p, "q", 3)
        names = ("coxa", "femur", "tibia")
        return {"leg": leg, "q": tuple(_num({names[j]: v}, names[j], float(lim.joint_lower_rad[leg, j]), float(lim.joint_upper_rad[leg, j]))
                                       for j, v in enumerate(q))}
    if kind == "lidar_mode":
        rate = None if p["rate_hz"] is None else _num(p, "rate_hz", *lim.lidar_rate_hz)
        sector = p["sector"]
        if sector is not None:
            sector = tuple(_num({"sector": v}, "sector", -2 * math.pi, 2 * math.pi) for v in _vec(p, "sector", 2))
            if not 0 < sector[1] - sector[0] <= 2 * math.pi + 1e-9:
                raise Rejected("out_of_range", "sector must be [start, end] with 0 < end - start <= 2 pi")
        return {"rate_hz": rate, "sector": sector}
    if kind == "leg_lost":
        return {"leg": _int(p, "leg", 0, 7), "lost": _bool(p, "lost")}
    if kind == "ack_alarm":
        if p["kind"] not in ALARM_KINDS:
            raise Rejected("out_of_range", f"kind must be one of {', '.join(ALARM_KINDS)}")
        return {"t_s": _num(p, "t_s", -1e12, 1e12), "kind": p["kind"]}
    if kind in ("goal", "set_pose"):
        b = lim.world_box_m
        out = {"x": _num(p, "x", -b, b), "y": _num(p, "y", -b, b)}
        if "yaw" in p and p["yaw"] is not None:
            out["yaw"] = _num(p, "yaw", -4 * math.pi, 4 * math.pi)
        elif kind == "set_pose":
            raise Rejected("missing_field", "set_pose: yaw must be a number")
        else:
            out["yaw"] = None
        return out
    return {}


def encode(kind: str, payload: Any) -> str:
    """A server -> browser frame (NaN never goes out: JSON has none; callers send None)."""
    return json.dumps([kind, payload], separators=(",", ":"), allow_nan=False)


def encode_value(value: Any) -> str:
    """One JSON value as ``encode`` writes it (a part spliced into a cached frame)."""
    return json.dumps(value, separators=(",", ":"), allow_nan=False)
