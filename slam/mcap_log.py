"""Reader of MCAP recordings for `spider slam`: ours (`spider run --record run.mcap`) or any ROS 2 bag.

Uses the ``mcap`` library's reader and the ``mcap_ros2`` CDR decoder (schemas come from the file;
no ROS install). Which scans it replays:

- ``/spider/scan_event`` (``spider_msgs/msg/ScanEvent``, written by spider/observers/mcap_recorder.py):
  every revolution exactly as the loop gave it to SLAM: float64 per-sample angles, ranges and time
  offsets, the exact stamp, and the odometry pose and covariance at that stamp. A replay feeds the
  engine the very same numbers as the live run, so it gives the same trajectory.
- otherwise (a bag from another robot) the first ``sensor_msgs/msg/LaserScan`` channel (``/scan``
  preferred): angles ``angle_min + i * angle_increment``, offsets ``i * time_increment``, stamp =
  header stamp, ranges outside [range_min, range_max] or not finite -> NaN; odometry from the
  first ``nav_msgs/msg/Odometry`` channel (``/odom`` preferred), interpolated at each scan's stamp
  (none: scan matching only).

The header is the ``spider`` metadata record (format, version, robot, world, spawn, seed, rate_hz,
lidar); a foreign bag gets {"format": "ros2"} and spawn (0, 0, 0). Messages are read in file order
(the order the recorder wrote them). A recording cut short (no footer: the process was killed before
the recorder closed it) gives the scans of its complete chunks, with ``header["truncated"]``.
Problems raise McapLogError naming the file.
"""

from __future__ import annotations

import bisect
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

import se2
from slam.spider_log import LogScan

MAGIC = b"\x89MCAP0\r\n"
SCAN_EVENT_TOPIC = "/spider/scan_event"
SCAN_EVENT_SCHEMA = "spider_msgs/msg/ScanEvent"
LASER_SCAN_SCHEMA = "sensor_msgs/msg/LaserScan"
ODOMETRY_SCHEMA = "nav_msgs/msg/Odometry"


class McapLogError(ValueError):
    """An MCAP recording is missing, not MCAP, truncated or has no scans; the message names the file."""


def is_mcap(path: str | Path) -> bool:
    """True if the file starts with the MCAP magic bytes."""
    with open(path, "rb") as f:
        return f.read(len(MAGIC)) == MAGIC


def _stamp_s(header: Any) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _header(metadata: dict[str, str] | None) -> dict:
    if metadata is None:
        return {"format": "ros2", "spawn": [0.0, 0.0, 0.0]}
    out: dict = dict(metadata)
    for key in ("spawn", "lidar"):
        if key in out:
            out[key] = json.loads(out[key])
    for key, kind in (("version", int), ("seed", int), ("rate_hz", float)):
        if key in out:
            out[key] = kind(out[key])
    out["world"] = out.get("world") or None
    return out


def _event_scan(msg: Any) -> LogScan:
    angles = np.asarray(msg.angles, dtype=float)
    ranges = np.asarray(msg.ranges, dtype=float)
    offsets = np.asarray(msg.offsets, dtype=float)
    quality = np.frombuffer(bytes(msg.quality), dtype=np.uint8).copy()
    if not len(angles) == len(ranges) == len(offsets) == len(quality):
        raise ValueError(f"scan arrays differ in length ({len(angles)}, {len(ranges)}, {len(offsets)}, {len(quality)})")
    return LogScan(stamp=float(msg.stamp), angles=angles, ranges=ranges, offsets=offsets, quality=quality,
                   odom_pose=np.asarray(msg.odom, dtype=float), odom_cov=np.asarray(msg.odom_cov, dtype=float).reshape(3, 3),
                   truth_pose=np.asarray(msg.truth, dtype=float) if msg.has_truth else None)


def _laser_scan(msg: Any) -> LogScan:
    ranges = np.asarray(msg.ranges, dtype=float)
    n = len(ranges)
    i = np.arange(n, dtype=float)
    ranges = np.where(np.isfinite(ranges) & (ranges >= msg.range_min) & (ranges <= msg.range_max), ranges, np.nan)
    intensities = np.asarray(msg.intensities, dtype=float)
    quality = np.clip(np.round(intensities), 0, 255).astype(np.uint8) if len(intensities) == n else np.zeros(n, np.uint8)
    return LogScan(stamp=_stamp_s(msg.header), angles=msg.angle_min + i * msg.angle_increment, ranges=ranges,
                   offsets=i * msg.time_increment, quality=quality, odom_pose=None, odom_cov=None, truth_pose=None)


def _pick(channels: dict[str, str], schema: str, preferred: str) -> str | None:
    """The topic to read for ``schema``: ``preferred`` if it has it, else the first such topic."""
    if channels.get(preferred) == schema:
        return preferred
    return next((topic for topic, name in channels.items() if name == schema), None)


def _odom_at(stamps: list[float], poses: np.ndarray, t: float) -> np.ndarray:
    """Odometry pose at ``t``, interpolated in SE(2) between the neighbouring messages (held at the ends)."""
    i = bisect.bisect_left(stamps, t)
    if i <= 0:
        return poses[0].copy()
    if i >= len(stamps):
        return poses[-1].copy()
    t0, t1 = stamps[i - 1], stamps[i]
    s = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
    return se2.compose(poses[i - 1], se2.relative(poses[i - 1], poses[i]) * s)


def is_complete(path: str | Path) -> bool:
    """True if the file ends with the MCAP magic (its footer was written: the recorder closed it)."""
    with open(path, "rb") as f:
        f.seek(0, 2)
        if f.tell() < 2 * len(MAGIC):
            return False
        f.seek(-len(MAGIC), 2)
        return f.read() == MAGIC


def load_log(path: str | Path) -> tuple[dict, list[LogScan]]:
    """Whole recording: (header, scans in file order) as spider_log.load_log gives them.

    A recording that was cut short (the process killed before the recorder closed it: no footer)
    gives the scans of its complete chunks and ``header["truncated"] = True``.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = Path(path)
    if not path.is_file():
        raise McapLogError(f"MCAP recording not found: {path}")
    if not is_mcap(path):
        raise McapLogError(f"{path}: not an MCAP file (no MCAP magic bytes)")
    if not is_complete(path):
        return _partial(path)
    scans: list[LogScan] = []
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            if summary is None:
                raise McapLogError(f"{path}: an MCAP file without a summary section; rewrite it with `mcap recover`")
            metadata = next((m.metadata for m in reader.iter_metadata() if m.name == "spider"), None)
            header = _header(metadata)
            channels = {c.topic: summary.schemas[c.schema_id].name if c.schema_id else "" for c in summary.channels.values()}
            if channels.get(SCAN_EVENT_TOPIC) == SCAN_EVENT_SCHEMA:
                for number, item in enumerate(reader.iter_decoded_messages(topics=[SCAN_EVENT_TOPIC], log_time_order=False), 1):
                    try:
                        scans.append(_event_scan(item.decoded_message))
                    except ValueError as exc:
                        raise McapLogError(f"{path}: {SCAN_EVENT_TOPIC} message {number}: {exc}") from exc
            else:
                scans = _ros_scans(path, reader, channels)
    except McapLogError:
        raise
    except (McapError, EOFError, ValueError, KeyError, UnicodeDecodeError) as exc:
        raise McapLogError(f"{path}: unreadable MCAP: {type(exc).__name__}: {exc}") from exc
    if not scans:
        raise McapLogError(f"{path}: no scans ({SCAN_EVENT_TOPIC} or a {LASER_SCAN_SCHEMA} channel) in the recording")
    return header, scans


def _partial(path: Path) -> tuple[dict, list[LogScan]]:
    """Scans of a cut-short recording: read in file order up to the first incomplete record."""
    from mcap.reader import NonSeekingReader
    from mcap_ros2.decoder import DecoderFactory

    metadata, scans = None, []
    with open(path, "rb") as f:
        try:
            for record in NonSeekingReader(f).iter_metadata():
                if record.name == "spider":
                    metadata = record.metadata
                    break
        except Exception:  # noqa: BLE001 (cut data can fail anywhere: record lengths, the decompressor)
            pass
    with open(path, "rb") as f:
        try:
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
            for item in reader.iter_decoded_messages(topics=[SCAN_EVENT_TOPIC], log_time_order=False):
                scans.append(_event_scan(item.decoded_message))
        except Exception:  # noqa: BLE001 (the cut: everything before it is kept)
            pass
    if not scans:
        raise McapLogError(f"{path}: cut short (no MCAP footer: the recorder was not closed) and no complete "
                           f"{SCAN_EVENT_TOPIC} message before the cut")
    header = _header(metadata)
    header["truncated"] = True
    return header, scans


def _ros_scans(path: Path, reader: Any, channels: dict[str, str]) -> list[LogScan]:
    """Scans of a plain ROS 2 bag: LaserScan + Odometry interpolated at each scan's stamp."""
    scan_topic = _pick(channels, LASER_SCAN_SCHEMA, "/scan")
    if scan_topic is None:
        raise McapLogError(f"{path}: no {SCAN_EVENT_TOPIC} and no {LASER_SCAN_SCHEMA} channel; topics: {', '.join(sorted(channels)) or '(none)'}")
    odom_topic = _pick(channels, ODOMETRY_SCHEMA, "/odom")
    topics = [scan_topic] + ([odom_topic] if odom_topic else [])
    raw: list[LogScan] = []
    odom_t: list[float] = []
    odom_p: list[tuple[float, float, float]] = []
    for item in reader.iter_decoded_messages(topics=topics, log_time_order=False):
        msg = item.decoded_message
        if item.channel.topic == scan_topic:
            raw.append(_laser_scan(msg))
        else:
            p = msg.pose.pose
            odom_t.append(_stamp_s(msg.header))
            odom_p.append((p.position.x, p.position.y, _yaw(p.orientation)))
    if not odom_t:
        return raw
    order = np.argsort(odom_t, kind="stable")
    stamps = [odom_t[k] for k in order]
    poses = np.asarray(odom_p, dtype=float)[order]
    return [LogScan(stamp=s.stamp, angles=s.angles, ranges=s.ranges, offsets=s.offsets, quality=s.quality,
                    odom_pose=_odom_at(stamps, poses, s.stamp), odom_cov=None, truth_pose=None) for s in raw]
