"""The lidar's mode: scan rate (motor speed) and scan sector, one definition for every backend.

An RPLidar samples at a fixed rate (about 2000 samples/s for an A1 in standard scan), so the
motor speed sets the samples per revolution: 5.5 Hz gives ~360, 10 Hz ~200. The device always
streams the whole 360 deg; a sector is cut in software (:func:`cut_sector`, used by the sim and
the real backend alike). A sector is [start, end] [rad], CCW in the sensor frame, running CCW
from start to end; it may wrap through +-pi (e.g. (2.5, -2.5) is the 100 deg behind the sensor).
None is the full circle.
"""

from __future__ import annotations

import math
import numpy as np

from spider.errors import ConfigError
from spider.robot.hal import LidarModeInfo, LidarScan

__all__ = ["LidarModeInfo", "RATE_RANGE_HZ", "check_rate", "check_sector", "cut_sector", "in_sector", "samples_per_rev"]

RATE_RANGE_HZ = {1: (2.0, 10.0), 2: (5.0, 15.0), 3: (5.0, 20.0)}  # RPLidar A1, A2, A3 motors (by model major)
MIN_SECTOR_RAD = math.radians(5.0)  # narrower than this leaves too few samples to match


def check_rate(rate_hz: float, valid_hz: tuple[float, float], where: str = "lidar rate_hz") -> float:
    """A finite rate inside ``valid_hz`` [Hz], else ConfigError naming the range."""
    lo, hi = valid_hz
    try:
        r = float(rate_hz)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: need a number of revolutions per second, got {rate_hz!r}") from None
    if not math.isfinite(r) or not lo <= r <= hi:
        raise ConfigError(f"{where}: {rate_hz!r} Hz is outside the motor's range {lo:g}-{hi:g} Hz")
    return r


def check_sector(sector: object, where: str = "lidar sector") -> tuple[float, float] | None:
    """(start, end) [rad] wrapped to [-pi, pi), or None for the full circle; ConfigError if not finite
    or narrower than MIN_SECTOR_RAD (start == end is ambiguous: full or empty, so it is refused)."""
    if sector is None:
        return None
    try:
        start, end = (float(v) for v in sector)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: need (start, end) in radians or None for 360 deg, got {sector!r}") from None
    if not (math.isfinite(start) and math.isfinite(end)):
        raise ConfigError(f"{where}: start and end must be finite radians, got {sector!r}")
    if sector_width(start, end) < MIN_SECTOR_RAD:
        raise ConfigError(f"{where}: ({start:g}, {end:g}) rad spans less than {math.degrees(MIN_SECTOR_RAD):g} deg "
                          "(start runs CCW to end; use None for the full circle)")
    return wrap(start), wrap(end)


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def sector_width(start: float, end: float) -> float:
    """CCW extent from start to end [rad], in [0, 2 pi)."""
    return (end - start) % (2 * math.pi)


def in_sector(angles: np.ndarray, sector: tuple[float, float] | None) -> np.ndarray:
    """(N,) bool: which CCW angles [rad] lie in [start, end] going CCW from start (None: all)."""
    if sector is None:
        return np.ones(np.shape(angles), dtype=bool)
    start, end = sector
    return np.mod(angles - start, 2 * np.pi) <= sector_width(start, end) + 1e-12


def cut_sector(scan: LidarScan, sector: tuple[float, float] | None) -> LidarScan:
    """The samples of ``scan`` inside ``sector``, order kept (angles ascending in [0, 2 pi)).

    ``stamp`` moves to the first kept sample's time and the offsets with it, so the contract
    (stamp = time of the first sample, offsets >= 0) still holds. None returns ``scan`` itself.
    """
    if sector is None:
        return scan
    keep = in_sector(scan.angles, sector)
    offsets = scan.offsets[keep]
    t_first = float(offsets.min()) if offsets.size else 0.0
    return LidarScan(stamp=scan.stamp + t_first, angles=scan.angles[keep], ranges=scan.ranges[keep],
                     offsets=offsets - t_first, quality=scan.quality[keep])


def samples_per_rev(sample_rate_hz: float, rate_hz: float) -> int:
    """Samples in one revolution at a fixed sample rate [samples/s] and motor rate [Hz]."""
    return max(1, round(sample_rate_hz / rate_hz))
