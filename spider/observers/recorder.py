"""--record FILE: every scan, command and (sim) ground-truth pose of a run, as a msgpack log for `spider slam`.

The format is the one slam/spider_log.py reads (its docstring is the reference); this writer uses:
a stream of msgpack maps (``msgpack.Unpacker(f)`` yields them in order), each with a
``kind``:

    header   format "spider-log", version 1, robot, lidar (the LidarSpec fields), world (sim, else
             None), spawn [x, y, yaw] (the SLAM start pose), seed, rate_hz
    command  t [s], command (class name: Walk, Stop, ServoPower, ...), fields {name: value}
    scan     stamp [s], angles, ranges, offsets (little-endian float64 bytes, (N,) each; ranges NaN
             = no return), quality (uint8 bytes), odom [x, y, yaw] (gait odometry, world frame, at
             the stamp), odom_cov (9 floats, row major), truth [x, y, yaw] at the stamp or None

Scans are flushed as they come, so a run cut short still leaves a readable log. The recorder is an
observer of the loop's state stream (spider/runtime/stream.py): ``publish(snap)`` writes the command when
it changes (at the snapshot's time) and every new scan of the snapshot.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from slam.spider_log import FORMAT, VERSION  # one format definition for writer and reader
from spider.robot.hal import CONTROL_RATE_HZ


class NullRecorder:
    """Stands in when nothing is recorded."""

    name = "recorder"

    def publish(self, snap: Any) -> None:
        pass

    def command(self, t: float, command: Any) -> None:
        pass

    def scan(self, scan: Any, odom_pose: Any, odom_cov: Any, truth_pose: Any) -> None:
        pass

    def close(self) -> None:
        pass


def _f8(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype="<f8").tobytes()


def plain(value: Any) -> Any:
    """numpy scalars and arrays (nested in tuples and lists) as plain Python values, for msgpack and JSON."""
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, (np.ndarray, tuple, list)):
        return [plain(v) for v in value]
    return value


class MsgpackRecorder:
    """Writes the log described above to ``path`` (created with its folder)."""

    name = "recorder"  # its time is the "log" stage of metrics.json

    def __init__(self, path: str | Path, description: Any, world: str | None, spawn: np.ndarray, seed: int,
                 rate_hz: float = CONTROL_RATE_HZ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._packer = msgpack.Packer(use_bin_type=True)
        lidar = {k: plain(v) for k, v in dataclasses.asdict(description.lidar).items()}
        self._write({"kind": "header", "format": FORMAT, "version": VERSION, "robot": description.name, "lidar": lidar,
                     "world": world, "spawn": plain(np.asarray(spawn, float)), "seed": int(seed), "rate_hz": float(rate_hz)})
        self.scans = 0
        self._last_command: Any = None

    def publish(self, snap: Any) -> None:
        """One snapshot of the stream: the command when it changed, then the scans that came in."""
        if snap.command != self._last_command:
            self.command(snap.t, snap.command)
            self._last_command = snap.command
        for event in snap.scans:
            self.scan(event.scan, event.odom, event.odom_cov, event.truth)

    def _write(self, message: dict) -> None:
        self._file.write(self._packer.pack(message))

    def command(self, t: float, command: Any) -> None:
        fields = {k: plain(v) for k, v in dataclasses.asdict(command).items()} if dataclasses.is_dataclass(command) else {}
        self._write({"kind": "command", "t": float(t), "command": type(command).__name__, "fields": fields})

    def scan(self, scan: Any, odom_pose: Any, odom_cov: Any, truth_pose: Any) -> None:
        self._write({
            "kind": "scan", "stamp": float(scan.stamp), "angles": _f8(scan.angles), "ranges": _f8(scan.ranges),
            "offsets": _f8(scan.offsets), "quality": np.ascontiguousarray(scan.quality, dtype=np.uint8).tobytes(),
            "odom": plain(np.asarray(odom_pose, float)), "odom_cov": plain(np.asarray(odom_cov, float).reshape(9)),
            "truth": None if truth_pose is None else plain(np.asarray(truth_pose, float)),
        })
        self.scans += 1
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


def make_recorder(path: str | Path | None, **header: Any) -> NullRecorder | MsgpackRecorder:
    """A msgpack recorder writing to ``path``, or the do-nothing recorder when ``path`` is None."""
    return NullRecorder() if path is None else MsgpackRecorder(path, **header)
