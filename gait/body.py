"""Body pose over the planted feet: where the feet are in the body frame when the body shifts and leans.

The walking frame is the nominal body frame: level, at the nominal body height, origin at the body
centre. The body pose (x, y, z, roll, pitch, yaw) is the body frame relative to the walking frame
(z: height above nominal; roll, pitch, yaw as ZYX intrinsic, R = Rz(yaw) Ry(pitch) Rx(roll)).
Feet fixed in the walking frame are seen in the body frame at R^T (p - t).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from gait.kinematics import Reach, out_of_reach
from gait.phase import in_stance, leg_phases
from gait.stability import margin_grids, support_polygon
from gait.transitions import expected_feet


def rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix (3, 3) R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def feet_in_body(feet_walk: np.ndarray, body_pose: np.ndarray) -> np.ndarray:
    """Feet (N, 3) [m] given in the walking frame, seen from a body at pose (x, y, z, roll, pitch, yaw) -> (N, 3)."""
    x, y, z, roll, pitch, yaw = np.asarray(body_pose, dtype=float).tolist()
    rel = np.asarray(feet_walk, dtype=float) - np.array([x, y, z])
    if roll == pitch == yaw == 0.0:
        return rel  # level body: R = I exactly, the product would only cost time
    return rel @ rotation_rpy(roll, pitch, yaw)  # rows: R^T (p - t)


def feet_in_walk(feet_body: np.ndarray, body_pose: np.ndarray) -> np.ndarray:
    """Inverse of ``feet_in_body``: feet (N, 3) in the body frame -> walking frame."""
    pose = np.asarray(body_pose, dtype=float)
    rot = rotation_rpy(pose[3], pose[4], pose[5])
    return np.asarray(feet_body, dtype=float) @ rot.T + pose[:3]


def posture_pose(height_m: float, nominal_height_m: float, roll: float, pitch: float, shift_x_m: float = 0.0,
                 shift_y_m: float = 0.0) -> np.ndarray:
    """Body pose (6,) for a posture: coxa axes ``height_m`` above ground, lean roll and pitch [rad], body shift x, y [m]."""
    return np.array([shift_x_m, shift_y_m, height_m - nominal_height_m, roll, pitch, 0.0])


# ---- body shift over the support polygon --------------------------------------------------------
# The CoM is taken at the body origin: the body carries about half the mass and the legs are
# placed symmetrically about it (a folded leg moves the whole-robot CoM by under 1 cm, which the
# margin's headroom covers). Shifting the body in x, y then moves the CoM by the same amount.


SHIFT_STEP_M = 0.005  # grid of candidate body shifts [m]
REACH_PENALTY_M = 1.0  # subtracted from the margin of a shift that puts a stance foot out of reach


class ShiftSchedule(NamedTuple):
    """A periodic body shift: ``points[k]`` (2,) [m] in the walking frame at cycle phase ``phis[k]``, linear between."""

    phis: np.ndarray  # (K,) ascending in [0, 1)
    points: np.ndarray  # (K, 2) [m]
    margin_m: float  # the least planned stability margin over the cycle [m]


def shift_grid(max_shift_m: float, step_m: float = 0.005) -> np.ndarray:
    """Candidate body shifts (M, 2) [m] on a square grid within +-max_shift_m in x and y."""
    n = max(int(round(max_shift_m / step_m)), 0)
    ax = np.linspace(-max_shift_m, max_shift_m, 2 * n + 1)
    return np.stack(np.meshgrid(ax, ax, indexing="ij"), axis=-1).reshape(-1, 2)


_DIST: dict[bytes, np.ndarray] = {}


def best_shifts(margins: np.ndarray, grid: np.ndarray, max_step_m: np.ndarray, sweeps: int = 3) -> tuple[np.ndarray, float]:
    """Grid indices (K,) of a cyclic shift sequence that keeps the least margin high; and that margin [m].

    ``margins`` (K, M): the margin at switch k of each grid point; ``max_step_m`` (K,): how far the
    shift may move from switch k to k+1. Start from the best constant shift (always within the
    steps), then a few coordinate-ascent sweeps move each point to its best grid point within the
    step of both neighbours: the least margin never decreases.
    """
    key = grid.tobytes()
    if key not in _DIST:
        _DIST.clear()
        _DIST[key] = np.linalg.norm(grid[:, None, :] - grid[None, :, :], axis=2)
    dist = _DIST[key]
    k_n = len(margins)
    idx = np.full(k_n, int(np.argmax(margins.min(axis=0))))
    for _ in range(sweeps if k_n > 1 else 0):
        for k in range(k_n):
            ok = (dist[idx[k - 1]] <= max_step_m[k - 1] + 1e-12) & (dist[idx[(k + 1) % k_n]] <= max_step_m[k] + 1e-12)
            idx[k] = int(np.argmax(np.where(ok, margins[k], -np.inf)))
    return idx, float(margins[np.arange(k_n), idx].min())


def shift_schedule(offsets: np.ndarray, duty: float, cycle_time_s: float, legs: np.ndarray, neutral_xy: np.ndarray,
                   twist: np.ndarray, end_velocity_frac: float, max_shift_m: float, shift_speed_mps: float,
                   step_m: float = SHIFT_STEP_M, reach: Reach | None = None,
                   counted_down: np.ndarray | None = None) -> ShiftSchedule:
    """The body shift over one cycle of a pattern that keeps the CoM inside the support polygon of the stance feet.

    The support changes only where a leg lifts or lands. At each such switch the shift must be
    inside both the polygon before and the one after (feet where steady walking at ``twist``
    puts them); between switches it moves linearly. For straight steady walking the stance feet
    and the shift both move linearly, so the margin, a concave function of their relative
    position, is least at the switches: the planned ``margin_m`` bounds the whole cycle.
    ``legs`` (8,) bool: the legs that walk (the lost ones never support). With ``reach``, shifts that
    would put a stance foot out of reach at a switch are taken only if no other shift is left.
    ``counted_down`` (8,) bool: legs planned as support even in swing (a leg whose swing no shift can make statically
    stable, gait/lost_legs.py ``one_side``: the plan then keeps the margin for the rest of the cycle).
    """
    legs = np.asarray(legs, dtype=bool)
    phis = np.unique(np.round(((duty - offsets[legs]) % 1.0), 12))  # lift-off phases of the working legs
    eps = 1e-6
    grid = shift_grid(max_shift_m, step_m)
    feet = expected_feet(leg_phases(phis[:, None], offsets), neutral_xy, twist, duty, cycle_time_s, end_velocity_frac)
    down = np.zeros(8, dtype=bool) if counted_down is None else np.asarray(counted_down, dtype=bool)
    before = (in_stance(leg_phases(phis[:, None] - eps, offsets), duty) | down) & legs
    after = (in_stance(leg_phases(phis[:, None] + eps, offsets), duty) | down) & legs
    hulls = [support_polygon(f[b]) for f, b in zip(feet, before)] + [support_polygon(f[a]) for f, a in zip(feet, after)]
    both = margin_grids(grid, hulls)
    margins = np.minimum(both[: len(phis)], both[len(phis):])  # (K, M)
    if reach is not None:
        body_feet = feet[:, None, :, :] - grid[None, :, None, :]  # (K, M, 8, 2): the feet seen from each shifted body
        stance = (before | after)[:, None, :]  # (K, 1, 8)
        margins = margins - REACH_PENALTY_M * out_of_reach(reach, body_feet, stance)
    gaps = (np.roll(phis, -1) - phis) % 1.0
    gaps[gaps == 0.0] = 1.0  # one switch per cycle
    idx, margin = best_shifts(margins, grid, shift_speed_mps * gaps * cycle_time_s)
    return ShiftSchedule(phis, grid[idx], margin)


def shift_at(phi: float, schedule: ShiftSchedule) -> np.ndarray:
    """The scheduled body shift (2,) [m] at cycle phase ``phi``: linear between the switch points, periodic."""
    phis, pts = schedule.phis, schedule.points
    k = int(np.searchsorted(phis, phi % 1.0, side="right")) - 1  # the switch at or before phi (-1: the last one)
    a, b = pts[k], pts[(k + 1) % len(phis)]
    span = (phis[(k + 1) % len(phis)] - phis[k]) % 1.0 or 1.0
    s = ((phi - phis[k]) % 1.0) / span
    return a + (b - a) * s
