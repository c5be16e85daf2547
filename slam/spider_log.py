"""Reader of the msgpack run logs that `spider run --record FILE` writes (spider/observers/recorder.py), for `spider slam`.

Format (version 1): a stream of msgpack maps (``msgpack.Unpacker(f, raw=False)`` yields them in
order); each has a ``kind`` (``type`` is accepted as a synonym):
  header   first message: format "spider-log", version 1, and optional fields robot, lidar {...},
           world, spawn [x, y, yaw] (the SLAM start pose, default 0), seed, rate_hz, description {...}
  scan     stamp [s]; angles, ranges, offsets: (N,) little-endian float64 bytes (ranges NaN = no
           return; angles [rad] CCW; offsets [s] since stamp); quality: (N,) uint8 bytes;
           optional odom [x, y, yaw] (world frame, at the stamp), odom_cov (9 floats, row major),
           truth [x, y, yaw] or None
  odom     stamp, pose [x, y, yaw], cov (9 floats): a separate odometry record; a later scan without
           its own odom gets the latest one
  truth    stamp, pose [x, y, yaw]: a separate ground-truth record (same rule)
  command  t or stamp [s], text or command + fields: ignored by the reader
Anything else (unknown kinds, wrong types, byte lengths that disagree, trailing bytes of a cut-off
message) raises SpiderLogError naming the file and the message number.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import msgpack
import numpy as np

FORMAT, VERSION = "spider-log", 1
KINDS = ("header", "scan", "odom", "truth", "command")


class SpiderLogError(ValueError):
    """A spider msgpack log is missing, truncated or malformed; the message names file and message."""


@dataclass(frozen=True)
class LogScan:
    """One recorded revolution; duck-types spider.robot.hal.LidarScan plus odometry and (sim) truth."""

    stamp: float  # [s]
    angles: np.ndarray  # (N,) [rad]
    ranges: np.ndarray  # (N,) [m], NaN = no return
    offsets: np.ndarray  # (N,) [s]
    quality: np.ndarray  # (N,) uint8
    odom_pose: np.ndarray | None  # (3,) or None when the log has no odometry
    odom_cov: np.ndarray | None  # (3, 3) or None
    truth_pose: np.ndarray | None  # (3,) or None


def is_spider_log(path: str | Path) -> bool:
    """True if the file starts with a msgpack map (a CARMEN log starts with text)."""
    with open(path, "rb") as f:
        first = f.read(1)
    return len(first) == 1 and (0x80 <= first[0] <= 0x8F or first[0] in (0xDE, 0xDF))


def _array(msg: dict, key: str, dtype: str, where: str) -> np.ndarray:
    value = msg.get(key)
    if not isinstance(value, (bytes, bytearray)):
        raise SpiderLogError(f"{where}: scan field '{key}' must be bytes, got {type(value).__name__}")
    size = np.dtype(dtype).itemsize
    if len(value) % size:
        raise SpiderLogError(f"{where}: scan field '{key}' has {len(value)} bytes, not a multiple of {size}")
    return np.frombuffer(value, dtype=dtype).astype(float if dtype == "<f8" else np.uint8)


def _pose(value: object, where: str, key: str) -> np.ndarray | None:
    if value is None:
        return None
    try:
        pose = np.asarray(value, dtype=float).reshape(3)
    except (TypeError, ValueError):
        raise SpiderLogError(f"{where}: '{key}' must be [x, y, yaw]") from None
    return pose


def _stamp(msg: dict, where: str) -> float:
    stamp = msg.get("stamp", msg.get("t"))
    if not isinstance(stamp, (int, float)) or not np.isfinite(stamp):
        raise SpiderLogError(f"{where}: missing or non-numeric 'stamp'")
    return float(stamp)


def iter_log(path: str | Path) -> Iterator[dict | LogScan]:
    """Yield the header (dict) first, then every scan (LogScan) in file order."""
    path = Path(path)
    if not path.is_file():
        raise SpiderLogError(f"spider log not found: {path}")
    size = path.stat().st_size
    odom = cov = truth = None
    with open(path, "rb") as f:
        unpacker = msgpack.Unpacker(f, raw=False, strict_map_key=False)
        number = end = 0
        try:
            for msg in unpacker:
                number, end = number + 1, unpacker.tell()
                where = f"{path}: message {number}"
                if not isinstance(msg, dict):
                    raise SpiderLogError(f"{where}: expected a map, got {type(msg).__name__}")
                kind = msg.get("kind", msg.get("type"))
                if number == 1:
                    if kind != "header" or msg.get("format") != FORMAT:
                        raise SpiderLogError(f"{where}: not a spider log (the first message must be a '{FORMAT}' header)")
                    if msg.get("version") != VERSION:
                        raise SpiderLogError(f"{where}: log version {msg.get('version')!r}; this reader reads version {VERSION}")
                    yield msg
                    continue
                if kind == "scan":
                    angles, ranges = _array(msg, "angles", "<f8", where), _array(msg, "ranges", "<f8", where)
                    offsets, quality = _array(msg, "offsets", "<f8", where), _array(msg, "quality", "u1", where)
                    if not len(angles) == len(ranges) == len(offsets) == len(quality):
                        raise SpiderLogError(f"{where}: scan arrays differ in length ({len(angles)}, {len(ranges)}, {len(offsets)}, {len(quality)})")
                    scan_odom = _pose(msg.get("odom"), where, "odom")
                    scan_cov = msg.get("odom_cov")
                    yield LogScan(
                        stamp=_stamp(msg, where), angles=angles, ranges=ranges, offsets=offsets, quality=quality,
                        odom_pose=scan_odom if scan_odom is not None else odom,
                        odom_cov=np.asarray(scan_cov, dtype=float).reshape(3, 3) if scan_cov is not None else cov,
                        truth_pose=_pose(msg.get("truth"), where, "truth") if msg.get("truth") is not None else truth,
                    )
                elif kind == "odom":
                    _stamp(msg, where)
                    odom = _pose(msg.get("pose"), where, "pose")
                    cov = np.asarray(msg["cov"], dtype=float).reshape(3, 3) if msg.get("cov") is not None else None
                elif kind == "truth":
                    _stamp(msg, where)
                    truth = _pose(msg.get("pose"), where, "pose")
                elif kind not in KINDS:
                    raise SpiderLogError(f"{where}: unknown message kind {kind!r}; valid: {', '.join(KINDS)}")
        except (msgpack.UnpackException, ValueError) as exc:
            if isinstance(exc, SpiderLogError):
                raise
            raise SpiderLogError(f"{path}: message {number + 1}: corrupt msgpack data: {exc}") from exc
        if number == 0:
            raise SpiderLogError(f"{path}: empty log (no header)")
        if end != size:
            raise SpiderLogError(f"{path}: message {number + 1}: truncated ({size - end} trailing bytes of a cut-off message)")


def load_log(path: str | Path) -> tuple[dict, list[LogScan]]:
    """Whole log: (header, scans in file order)."""
    records = iter(iter_log(path))
    header = next(records)
    scans = list(records)
    if not scans:
        raise SpiderLogError(f"{path}: no scans in the log")
    return header, scans  # type: ignore[return-value]
