"""Snapshot -> the page's messages (``state``, ``scan``, ``map``, ``debug``), and the ``hello`` sent once.

Plain functions; the server only calls them. Numbers are rounded to what a screen shows; the map
and the matcher's grids go as PNG images (base64), which is where the bytes are.
"""

from __future__ import annotations

import base64
import dataclasses
import io
import math
from typing import Any

import numpy as np
from PIL import Image

from gait.kinematics import LegGeometry, foot_positions, leg_plane_fk
from slam.map_io import to_pixels
from spider.robot.servo import ServoLayer


def _r(a: Any, nd: int = 4) -> Any:
    """A float array as nested lists rounded to ``nd`` decimals, NaN -> None (JSON has no NaN)."""
    arr = np.round(np.asarray(a, dtype=float), nd)
    out = arr.tolist()
    if np.isfinite(arr).all():
        return out
    return np.where(np.isfinite(arr), arr, None).tolist()


def _png(pixels: np.ndarray) -> str:
    buf = io.BytesIO()
    Image.fromarray(pixels).save(buf, format="PNG", compress_level=3)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def workspace_outline(geom: LegGeometry, n: int = 24) -> list[list[float]]:
    """Boundary of the foot's reachable (r, z) set in the leg plane [m]: the four arcs where one joint is at a limit."""
    lo, hi = geom.lower, geom.upper
    f = np.concatenate([np.linspace(lo[1], hi[1], n), np.full(n, hi[1]), np.linspace(hi[1], lo[1], n), np.full(n, lo[1])])
    t = np.concatenate([np.full(n, lo[2]), np.linspace(lo[2], hi[2], n), np.full(n, hi[2]), np.linspace(hi[2], lo[2], n)])
    r, z = leg_plane_fk(geom, f, t)
    return _r(np.stack([r, z], axis=1))


def hello(desc: Any, geom: LegGeometry, limits: Any, client_id: int, sim: bool) -> dict:
    """What the page needs once: geometry to draw the legs, the limits of every control."""
    return {
        "client": client_id, "sim": sim, "leg_names": list(desc.leg_names),
        "geometry": {"mount": _r(geom.mount), "yaw": _r(geom.yaw), "coxa": geom.coxa, "femur": geom.femur, "tibia": geom.tibia,
                     "lower": _r(geom.lower), "upper": _r(geom.upper), "body_size": _r(desc.body_size_m),
                     "workspace_rz": workspace_outline(geom)},
        "limits": {"max_speed_mps": limits.max_speed_mps, "max_yaw_rate_rad_s": limits.max_yaw_rate_rad_s,
                   "height_min_m": limits.height_min_m, "height_max_m": limits.height_max_m, "max_lean_rad": limits.max_lean_rad,
                   "lidar_rate_hz": list(limits.lidar_rate_hz)},
        "lidar": {"max_range_m": float(desc.lidar.range_max_m) if hasattr(desc.lidar, "range_max_m") else 12.0},
    }


def state(snap: Any, geom: LegGeometry, servo: ServoLayer) -> dict:
    """The 20+ Hz message: time, command, joints, feet, servo ticks, pose, counters."""
    q = np.asarray(snap.q, dtype=float)
    clamped, _ = servo.clamp(q)
    ticks = servo.servo_deg_to_ticks(servo.joint_to_servo_deg(clamped))
    st = dict(snap.status or {})
    out = {
        "t": round(float(snap.t), 3), "tick": int(snap.tick), "command": _command_text(snap.command), "source": snap.source,
        "q": _r(q), "feet": _r(foot_positions(geom, clamped)), "phases": _r(snap.phases, 3), "powered": bool(snap.powered),
        "ticks": ticks.tolist(), "clamped": (clamped != q).tolist(), "pose": _r(snap.pose), "odom": _r(snap.odom),
        "slam_pose": None if snap.slam_pose is None else _r(snap.slam_pose), "mapping": bool(snap.mapping),
        "scan_seq": int(snap.scan_seq), "map_seq": int(snap.map_seq), "debug_seq": int(snap.debug_seq),
        "status": plain(st),
    }
    if snap.truth is not None:
        out["truth"] = {"pose": _r(snap.truth.pose), "z": round(float(snap.truth.position[2]), 4), "fallen": bool(snap.truth.fallen)}
    if snap.localization is not None:
        out["localization"] = _localization(snap.localization)
    if snap.twin is not None:
        out["twin"] = twin(snap.twin)
    if snap.nav is not None:
        out["nav"] = plain(snap.nav if isinstance(snap.nav, dict) else getattr(snap.nav, "__dict__", str(snap.nav)))
    return out


def twin(status: dict) -> dict:
    """The shadow twin's status (spider/twin/shadow.py ``status_dict``) for the page: the diagnosis cut to its top three."""
    out = dict(status)
    diag = out.get("diagnosis")
    if isinstance(diag, dict) and diag.get("ranked"):
        out["diagnosis"] = {**diag, "ranked": diag["ranked"][:3]}
    return plain(out)


def twin_hello(shadow: Any) -> dict | None:
    """Once per page: None when the run has no shadow twin (the page says "twin off"), else its alarm thresholds."""
    if shadow is None:
        return None
    return {"thresholds": shadow.th.to_dict()}


def scan(snap: Any) -> dict | None:
    """The latest revolution in the sensor frame: angles [rad], ranges [m] (None: no return)."""
    ev = snap.latest_scan
    if ev is None:
        return None
    s = ev.scan
    return {"seq": int(snap.scan_seq), "stamp": round(float(s.stamp), 3), "angles": _r(s.angles, 4), "ranges": _r(s.ranges, 3)}


def grid_map(snap: Any) -> dict | None:
    """The SLAM map as a trinary PNG (Nav2 pixels: 0 wall, 254 free, 205 unknown), top row first."""
    m = snap.map
    if m is None:
        return None
    px = to_pixels(m)
    return {"seq": int(snap.map_seq), "png": _png(px), "width": int(px.shape[1]), "height": int(px.shape[0]),
            "resolution": float(m.resolution), "origin": [float(v) for v in m.origin[:2]], "walls": int(np.count_nonzero(px == 0))}


def debug(snap: Any) -> dict | None:
    """The matcher's correlation grid (probabilities) and score grid of the latest match as grey PNGs.

    The page captions them with what they are and their scale: the correlation grid is the submap's
    occupancy probability (black 0 .. white 1), ``correlation_shape`` cells of ``resolution`` m; the score
    grid is the match score over the x/y shifts of +-``window_m`` at the best angle, stretched from
    ``score_min`` (black) to ``score_max`` (white)."""
    d = snap.debug
    if not d or d.get("correlation_grid") is None:
        return None
    corr = np.asarray(d["correlation_grid"], dtype=float)
    score = np.asarray(d["score_grid"], dtype=float) if d.get("score_grid") is not None else np.zeros((1, 1))
    span = float(np.ptp(score)) if score.size else 0.0
    score_px = (255 * (score - score.min()) / span) if span > 0 else np.zeros_like(score)
    lc = d.get("loop_closures", 0)
    res = d.get("resolution")
    win = (score.shape[0] - 1) // 2
    return {"seq": int(snap.debug_seq), "correlation_png": _png((255 * np.clip(corr, 0, 1))[::-1].astype(np.uint8)),
            "score_png": _png(score_px[::-1].astype(np.uint8)), "resolution": res,
            "origin": list(d.get("correlation_grid_origin") or (0.0, 0.0)), "loop_closures": lc if isinstance(lc, int) else len(lc),
            "score_max": round(float(score.max()), 4) if score.size else None,
            "score_min": round(float(score.min()), 4) if score.size else None,
            "correlation_shape": [int(corr.shape[0]), int(corr.shape[1])], "score_shape": [int(score.shape[0]), int(score.shape[1])],
            "window_m": None if res is None else round(win * float(res), 4), "submap": plain(d.get("submap_index"))}


def _localization(loc: Any) -> dict:
    get = loc.get if isinstance(loc, dict) else lambda k, d=None: getattr(loc, k, d)
    parts = get("particles")
    out: dict = {}
    if parts is not None:
        p = np.asarray(parts, dtype=float).reshape(-1, np.asarray(parts).shape[-1])[:, :3]
        step = max(1, len(p) // 500)
        out["particles"] = _r(p[::step], 3)
    for k in ("pose", "estimate"):
        if get(k) is not None:
            out["pose"] = _r(get(k))
    return out


def _command_text(c: Any) -> str:
    return type(c).__name__ + ("" if not getattr(c, "__dict__", None) else
                               "(" + ", ".join(f"{k}={_fmt(v)}" for k, v in vars(c).items()) + ")")


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, (tuple, list)):
        return "(" + ", ".join(_fmt(x) for x in v) + ")"
    return str(v)


def plain(v: Any) -> Any:
    """JSON-safe copy: numpy -> lists/floats, NaN/inf -> None, unknown objects -> str."""
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return plain(dataclasses.asdict(v))
    if hasattr(v, "_asdict"):  # NamedTuple
        return plain(v._asdict())
    if isinstance(v, dict):
        return {str(k): plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return plain(v.tolist())
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if v is None or isinstance(v, (bool, int, str)):
        return v
    return str(v)
