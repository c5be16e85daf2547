"""CARMEN log reader (FLASER, ODOM, ROBOTLASER1; plain or .gz) for the classic 2D SLAM datasets.

Lines used (other message types and '#' comments are skipped):
  FLASER n r1..rn x y theta odom_x odom_y odom_theta ipc_timestamp ipc_hostname logger_timestamp
  ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n r1..rn
              m v1..vm laser_x laser_y laser_theta robot_x robot_y robot_theta
              tv rv forward_safety side_safety turn_axis ipc_timestamp ipc_hostname logger_timestamp
  ODOM x y theta tv rv accel ipc_timestamp ipc_hostname logger_timestamp
FLASER beams run evenly from -90 to +90 deg (CCW, x forward). No return (a range >= the dataset's
no-return value, 80 m: MIT writes 81.91, Intel 81.83; or >= ROBOTLASER1's max_range) becomes NaN.
ROBOTLASER1 gives the beam geometry (start angle, resolution, checked against the field of view),
the sensor's maximum range, and the laser's and the robot's odometry poses: the scan carries the laser
pose in the robot frame (``sensor_pose``, 0.22 m ahead on the Freiburg hospital log) and the robot pose
as its odometry, so SLAM reports robot poses (what the relations score).
Stamps are ipc_timestamp. Scans come in file order (Intel's stamps go backwards 631 times: keep
file order, look poses up by stamp).
"""

from __future__ import annotations

import gzip
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import se2

NO_RETURN_M = 80.0  # ranges at or beyond this are "no return" in FLASER logs (81.91 MIT, 81.83 Intel)


class CarmenFormatError(ValueError):
    """A CARMEN log is empty, truncated or has a malformed line; the message names file and line."""


@dataclass(frozen=True)
class CarmenScan:
    """One laser scan from a CARMEN log; duck-types spider.robot.hal.LidarScan plus the odometry pose."""

    stamp: float  # ipc_timestamp [s]
    angles: np.ndarray  # (N,) [rad], CCW, ascending
    ranges: np.ndarray  # (N,) [m], NaN = no return
    odom_pose: np.ndarray  # (3,) odometry of the robot (base) [m, m, rad] at the scan time
    offsets: np.ndarray = field(default=None)  # type: ignore[assignment]  # (N,) [s], zeros (no per-beam time)
    quality: np.ndarray = field(default=None)  # type: ignore[assignment]  # (N,) uint8, 0 where no return
    sensor_pose: np.ndarray | None = None  # (3,) laser pose in the robot frame (ROBOTLASER1); None: at the robot origin
    max_range_m: float = NO_RETURN_M  # the sensor's maximum range: readings at or beyond it are no return

    def __post_init__(self) -> None:
        n = len(self.ranges)
        if self.offsets is None:
            object.__setattr__(self, "offsets", np.zeros(n))
        if self.quality is None:
            object.__setattr__(self, "quality", np.where(np.isnan(self.ranges), 0, 63).astype(np.uint8))


@dataclass(frozen=True)
class CarmenOdom:
    stamp: float  # ipc_timestamp [s]
    pose: np.ndarray  # (3,) [m, m, rad]


def _open(path: Path):  # noqa: ANN202
    with open(path, "rb") as f:
        gz = f.read(2) == b"\x1f\x8b"
    return gzip.open(path, "rt", errors="replace") if gz else open(path, errors="replace")


def _floats(tokens: list[str], where: str) -> np.ndarray:
    try:
        return np.array(tokens, dtype=float)
    except ValueError:
        bad = next(t for t in tokens if not _is_float(t))
        raise CarmenFormatError(f"{where}: non-numeric field '{bad}'") from None


def _is_float(token: str) -> bool:
    try:
        float(token)
        return True
    except ValueError:
        return False


def _need(tokens: list[str], count: int, where: str, what: str) -> None:
    if len(tokens) < count:
        raise CarmenFormatError(f"{where}: {what} needs at least {count} fields, got {len(tokens)} (truncated line?)")


def flaser_angles(n: int) -> np.ndarray:
    """FLASER beam angles (n,) [rad]: evenly -90 .. +90 deg."""
    return np.linspace(-np.pi / 2, np.pi / 2, n) if n > 1 else np.zeros(n)


def parse_line(line: str, where: str) -> CarmenScan | CarmenOdom | None:
    """One log line -> a scan, an odometry record, or None (comment / other message type)."""
    tokens = line.split()
    if not tokens or tokens[0].startswith("#"):
        return None
    kind = tokens[0]
    if kind == "FLASER":
        _need(tokens, 2, where, "FLASER")
        n = _count(tokens[1], where)
        # type n ranges(n) x y theta odom_x odom_y odom_theta ipc_timestamp hostname logger_timestamp
        if len(tokens) != n + 11:
            raise CarmenFormatError(f"{where}: FLASER with {n} ranges needs {n + 11} fields, got {len(tokens)}")
        values = _floats(tokens[2 : n + 9], where)
        _floats([tokens[n + 10]], where)
        ranges = values[:n].copy()
        ranges[~(ranges < NO_RETURN_M) | (ranges <= 0.0)] = np.nan
        return CarmenScan(stamp=float(values[n + 6]), angles=flaser_angles(n), ranges=ranges, odom_pose=values[n + 3 : n + 6].copy())
    if kind == "ROBOTLASER1":
        _need(tokens, 10, where, "ROBOTLASER1")
        head = _floats(tokens[1:8], where)  # type start fov resolution max_range accuracy remission_mode
        n = _count(tokens[8], where)
        _need(tokens, 9 + n + 1, where, f"ROBOTLASER1 with {n} ranges")
        m = _count(tokens[9 + n], where)
        expected = 9 + n + 1 + m + 14
        if len(tokens) != expected:
            raise CarmenFormatError(f"{where}: ROBOTLASER1 with {n} ranges and {m} remissions needs {expected} fields, got {len(tokens)}")
        ranges = _floats(tokens[9 : 9 + n], where)
        tail = _floats(tokens[10 + n + m : expected - 2], where)  # laser pose(3) robot pose(3) tv rv fs ss ta ipc_ts
        _floats([tokens[-1]], where)
        start, fov, resolution, max_range = head[1], head[2], head[3], head[4]  # beam i at start + i * resolution
        if n and not (resolution > 0 and (n - 1) * resolution <= fov + 0.5 * resolution):
            raise CarmenFormatError(f"{where}: ROBOTLASER1 with {n} beams {resolution} rad apart exceeds its fov {fov} rad")
        max_range = max_range if max_range > 0 else NO_RETURN_M
        ranges[~(ranges < min(max_range, NO_RETURN_M)) | (ranges <= 0.0)] = np.nan
        angles = start + resolution * np.arange(n)
        laser, robot = tail[0:3], tail[3:6]
        return CarmenScan(stamp=float(tail[11]), angles=angles, ranges=ranges, odom_pose=robot.copy(),
                          sensor_pose=se2.relative(robot, laser), max_range_m=float(max_range))
    if kind == "ODOM":
        if len(tokens) != 10:
            raise CarmenFormatError(f"{where}: ODOM needs 10 fields, got {len(tokens)}")
        values = _floats(tokens[1:8], where)
        _floats([tokens[9]], where)
        return CarmenOdom(stamp=float(values[6]), pose=values[:3].copy())
    return None


def _count(token: str, where: str) -> int:
    try:
        n = int(token)
    except ValueError:
        raise CarmenFormatError(f"{where}: the beam count must be an integer, got '{token}'") from None
    if n < 0:
        raise CarmenFormatError(f"{where}: negative beam count {n}")
    return n


def iter_log(path: str | Path) -> Iterator[CarmenScan | CarmenOdom]:
    """Stream scans and odometry records in file order; raises CarmenFormatError naming the line."""
    path = Path(path)
    if not path.is_file():
        raise CarmenFormatError(f"CARMEN log not found: {path}")
    any_record = False
    with _open(path) as f:
        try:
            for number, line in enumerate(f, start=1):
                record = parse_line(line, f"{path}:{number}")
                if record is not None:
                    any_record = True
                    yield record
        except (EOFError, OSError) as exc:  # a cut-off .gz
            raise CarmenFormatError(f"{path}: truncated or corrupt compressed file: {exc}") from exc
    if not any_record:
        raise CarmenFormatError(f"{path}: no FLASER, ROBOTLASER1 or ODOM lines (empty log?)")


def load_log(path: str | Path) -> tuple[list[CarmenScan], list[CarmenOdom]]:
    """Whole log: (scans in file order, odometry records in file order)."""
    scans: list[CarmenScan] = []
    odom: list[CarmenOdom] = []
    for record in iter_log(path):
        (scans if isinstance(record, CarmenScan) else odom).append(record)
    if not scans:
        raise CarmenFormatError(f"{path}: no laser scans (FLASER or ROBOTLASER1 lines)")
    return scans, odom
