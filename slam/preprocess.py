"""Scan preprocessing: range gating, de-skewing with per-sample time offsets, voxel downsampling.

De-skew (as KISS-ICP / Cartographer do for rotating heads): sample k was taken at stamp + offset_k
while the body moved with velocity v = (vx, vy, omega) in its own frame; under constant velocity
the sensor pose at that time, seen from the pose at the stamp, is exp(v * offset_k), so the
point in the stamp frame is exp(v * offset_k) * p_k.
"""

from __future__ import annotations

import math

import numba
import numpy as np

import se2


def scan_to_points(
    angles: np.ndarray,  # (N,) [rad]
    ranges: np.ndarray,  # (N,) [m], NaN = no return
    offsets: np.ndarray | None = None,  # (N,) [s] since the stamp
    min_range_m: float = 0.15,
    max_range_m: float = 12.0,
    velocity: np.ndarray | None = None,  # (3,) body twist [m/s, m/s, rad/s]
    sensor_pose: np.ndarray | None = None,  # (3,) sensor in the body frame; None: the body origin
) -> np.ndarray:
    """Valid returns as points (K, 2) [m] in the body frame at the scan stamp (de-skewed).

    Without ``sensor_pose`` the sensor frame is the body frame. De-skewing moves the body, so it comes
    after the sensor -> body transform.
    """
    angles, ranges = np.asarray(angles, dtype=float), np.asarray(ranges, dtype=float)
    sensor = (0.0, 0.0, 0.0, False) if sensor_pose is None else (*(float(v) for v in sensor_pose), True)
    pts, keep = _gate_points(np.ascontiguousarray(angles), np.ascontiguousarray(ranges), float(min_range_m),
                             float(max_range_m), *sensor)
    if velocity is None or offsets is None or not np.any(velocity):
        return pts
    dt = np.asarray(offsets, dtype=float)[keep]
    if not np.any(dt):
        return pts
    poses = se2.exp(np.asarray(velocity, dtype=float)[None, :] * dt[:, None])  # (K, 3)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    return np.stack([poses[:, 0] + c * pts[:, 0] - s * pts[:, 1], poses[:, 1] + s * pts[:, 0] + c * pts[:, 1]], axis=1)


@numba.njit(cache=True, nogil=True)
def _gate_points(angles, ranges, min_r, max_r, sx, sy, sth, transform):  # noqa: ANN001
    """Valid returns (finite, in [min_r, max_r]) as points (K, 2) and the mask (N,); with ``transform`` moved
    from the sensor frame by (sx, sy, sth).

    One pass instead of ten numpy calls on 180-360 beams (their overhead was most of the cost); the same
    operations in the same order as r cos(a), r sin(a) and se2.transform_points, so the same floats.
    """
    n = len(ranges)
    keep = np.empty(n, np.bool_)
    k = 0
    for i in range(n):
        r = ranges[i]
        keep[i] = math.isfinite(r) and r >= min_r and r <= max_r
        k += keep[i]
    pts = np.empty((k, 2))
    c, s = math.cos(sth), math.sin(sth)
    j = 0
    for i in range(n):
        if keep[i]:
            x, y = ranges[i] * math.cos(angles[i]), ranges[i] * math.sin(angles[i])
            if transform:
                x, y = sx + c * x - s * y, sy + s * x + c * y
            pts[j, 0], pts[j, 1] = x, y
            j += 1
    return pts, keep


@numba.njit(cache=True, nogil=True)
def _voxel_means(px, py, voxel):  # noqa: ANN001
    n = len(px)
    keys = np.empty(n, np.int64)
    for k in range(n):
        keys[k] = int(math.floor(px[k] / voxel)) * 2_000_003 + int(math.floor(py[k] / voxel))
    order = np.argsort(keys, kind="mergesort")  # stable: ties keep scan order
    sx = np.zeros(n)
    sy = np.zeros(n)
    cnt = np.zeros(n)
    first = np.empty(n, np.int64)
    m = -1
    last = 0
    for i in range(n):
        k = order[i]
        if m < 0 or keys[k] != last:
            m += 1
            last = keys[k]
            first[m] = k
        sx[m] += px[k]
        sy[m] += py[k]
        cnt[m] += 1.0
    m += 1
    out = np.empty((m, 2))
    idx = np.argsort(first[:m])  # first-seen (scan) order
    for j in range(m):
        g = idx[j]
        out[j, 0] = sx[g] / cnt[g]
        out[j, 1] = sy[g] / cnt[g]
    return out


def voxel_filter(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """One point per occupied voxel (the centroid of its points), in first-seen order. (K, 2) -> (M, 2)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0 or voxel_m <= 0:
        return pts
    return _voxel_means(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), float(voxel_m))
