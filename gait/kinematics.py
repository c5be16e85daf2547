"""Leg forward kinematics over numpy arrays: the joint convention shared by gait, sim and real.

Convention (one leg, all legs at once with arrays):
    The coxa axis is vertical at the leg's mount point ``mount`` (body frame) and the leg points
    along ``yaw + q_coxa`` (counter-clockwise from body x). In the leg's vertical plane, with r
    outward and z up, the femur axis sits ``coxa`` metres out from the coxa axis; femur and tibia
    are pitch joints whose positive direction lifts the distal end:

        r = coxa + femur * cos(q_femur) + tibia * cos(q_femur + q_tibia)
        z =        femur * sin(q_femur) + tibia * sin(q_femur + q_tibia)
        foot = mount + (r cos(yaw + q_coxa), r sin(yaw + q_coxa), z)

    q = 0 is the leg stretched out horizontally. The standing pose has q_tibia < 0 (knee up,
    the spider's elbow choice). The foot point is the centre of the spherical foot.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from se2 import wrap as _wrap, wrap1 as _wrap1


class LegGeometry(NamedTuple):
    """Geometry of the eight legs, the kinematic part of the robot description."""

    mount: np.ndarray  # (8, 3) coxa axis positions in the body frame [m]
    yaw: np.ndarray  # (8,) leg direction at q_coxa = 0 [rad]
    coxa: float  # coxa axis -> femur axis [m]
    femur: float  # femur axis -> tibia axis [m]
    tibia: float  # tibia axis -> foot centre [m]
    lower: np.ndarray  # (3,) joint lower limits [rad] (coxa, femur, tibia)
    upper: np.ndarray  # (3,) joint upper limits [rad]


def leg_plane_fk(geom: LegGeometry, q_femur: np.ndarray, q_tibia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Foot (r, z) in the leg plane, relative to the coxa axis at mount height [m]."""
    a = q_femur + q_tibia
    r = geom.coxa + geom.femur * np.cos(q_femur) + geom.tibia * np.cos(a)
    z = geom.femur * np.sin(q_femur) + geom.tibia * np.sin(a)
    return r, z


def foot_positions(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """Foot centres in the body frame for joint angles ``q`` (8, 3) [rad] -> (8, 3) [m]."""
    q = np.asarray(q, dtype=float)
    r, z = leg_plane_fk(geom, q[:, 1], q[:, 2])
    heading = geom.yaw + q[:, 0]
    return geom.mount + np.stack([r * np.cos(heading), r * np.sin(heading), z], axis=-1)


def leg_ik(geom: LegGeometry, foot_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles for foot centres in the body frame (8, 3) -> (q (8, 3) [rad], reachable (8,) bool).

    Law of cosines in the leg plane with the knee-up elbow (q_tibia <= 0; the tibia limits keep
    every in-limit pose knee-up, so the solution is unique and FK/IK agree over the whole range).
    The leg plane may hold the foot *behind* the coxa axis (r < 0 in ``leg_plane_fk``, e.g. femur
    folded up and tibia folded in): the horizontal heading is then the leg direction + pi, and
    that branch is taken when the direct one needs a coxa angle outside the limits.

    Reachable set: the feet of in-limit joint angles, exactly. Anything else (too far, too close,
    or needing angles beyond the limits) goes to the nearest reachable point (exact, see
    ``_nearest_in_limits``). The result is always finite and within limits, and ``reachable`` is
    False for that leg.
    """
    p = np.asarray(foot_body, dtype=float) - geom.mount
    f, t = geom.femur, geom.tibia
    d_min, d_max = abs(f - t) + 1e-9, f + t - 1e-9
    consts = (geom.coxa, d_min, d_max, f**2 + t**2, 2 * f * t, f**2, t**2, 2 * f, *geom.lower.tolist(), *geom.upper.tolist())
    # One leg at a time in plain floats: for a handful of legs this is faster than numpy, whose
    # cost is per call, not per element (the gait solves every leg twice per 50 Hz tick).
    rows = [_leg_ik_one(x, y, z, yaw, consts) for (x, y, z), yaw in zip(p.tolist(), geom.yaw.tolist())]
    solved = np.array(rows, dtype=float).reshape(len(p), 4)
    clamped, reachable = solved[:, :3], solved[:, 3] > 0.5
    if not all(row[3] for row in rows):
        out = ~reachable
        clamped[out] = _nearest_in_limits(geom, np.flatnonzero(out), clamped[out], p[out])
    return clamped, reachable


def _leg_ik_one(x: float, y: float, z: float, yaw: float, consts: tuple[float, ...]) -> tuple[float, float, float, float]:
    """``leg_ik`` for one foot (x, y, z) relative to its mount -> (q_coxa, q_femur, q_tibia) clamped, 1.0 if reachable else 0.0.

    ``consts``: coxa, the reach d_min, d_max [m], with femur f and tibia t: f^2 + t^2, 2 f t, f^2, t^2, 2 f (the law of
    cosines' constant parts), the lower then upper joint limits [rad].
    """
    coxa, d_min, d_max, f2_t2, two_ft, f2, t2, two_f, lo0, lo1, lo2, hi0, hi1, hi2 = consts
    rho = math.hypot(x, y)
    q0 = _wrap1(math.atan2(y, x) - yaw) if rho > 0.0 else 0.0  # foot ahead of the coxa axis (the usual case)
    r = rho
    if not lo0 - _TOL <= q0 <= hi0 + _TOL:
        q_back = _wrap1(q0 + math.pi)  # foot behind it: signed horizontal distance -rho
        if lo0 - _TOL <= q_back <= hi0 + _TOL:
            q0, r = q_back, -rho
    r -= coxa
    d = math.hypot(r, z)
    d_c = _clamp(d, d_min, d_max)
    cos_knee = (f2_t2 - d_c**2) / two_ft
    q2 = math.acos(_clamp(cos_knee, -1.0, 1.0)) - math.pi  # knee up
    cos_a = (f2 + d_c**2 - t2) / (two_f * d_c)
    q1 = _wrap1(math.atan2(z, r) + math.acos(_clamp(cos_a, -1.0, 1.0)))
    c0, c1, c2 = _clamp(q0, lo0, hi0), _clamp(q1, lo1, hi1), _clamp(q2, lo2, hi2)
    ok = d_min <= d <= d_max and abs(c0 - q0) <= _TOL and abs(c1 - q1) <= _TOL and abs(c2 - q2) <= _TOL
    return c0, c1, c2, float(ok)


def _nearest_in_limits(geom: LegGeometry, legs: np.ndarray, q0: np.ndarray, p: np.ndarray) -> np.ndarray:
    """In-limit joint angles (N, 3) whose feet are nearest to targets ``p`` (N, 3) (relative to the mounts).

    Exact: for a fixed leg-plane point the best coxa angle is the in-limit one closest to the
    target's bearing (points ahead of the coxa axis) or to the bearing + pi (points behind it);
    for each of those two, the nearest point of the leg-plane workspace is the target itself if
    it is inside, else the nearest point of its boundary, four circular arcs (one joint at a limit).
    """
    lo, hi = geom.lower, geom.upper
    f, t = geom.femur, geom.tibia
    rho, z_t = np.hypot(p[:, 0], p[:, 1]), p[:, 2]
    bearing = _wrap(np.arctan2(p[:, 1], p[:, 0]) - geom.yaw[legs])
    best_q, best_d2 = q0.copy(), np.full(len(p), np.inf)
    for coxa in (_arc_clamp(bearing, lo[0], hi[0]), _arc_clamp(bearing + np.pi, lo[0], hi[0])):
        off = bearing - coxa
        r_t = rho * np.cos(off) - geom.coxa  # target in the leg plane, from the femur axis
        lateral2 = (rho * np.sin(off)) ** 2
        cands = []  # (q_femur, q_tibia) candidates
        for q2 in (lo[2], hi[2]):  # tibia at a limit: arc about the femur axis
            beta = np.arctan2(t * np.sin(q2), f + t * np.cos(q2))
            cands.append((_arc_clamp(np.arctan2(z_t, r_t) - beta, lo[1], hi[1]), np.full_like(r_t, q2)))
        for q1 in (lo[1], hi[1]):  # femur at a limit: arc about the knee
            kr, kz = f * np.cos(q1), f * np.sin(q1)
            cands.append((np.full_like(r_t, q1), _arc_clamp(np.arctan2(z_t - kz, r_t - kr) - q1, lo[2], hi[2])))
        d = np.hypot(r_t, z_t)  # inside the workspace: the plane IK itself
        cos_knee = np.clip((f**2 + t**2 - d**2) / (2 * f * t), -1.0, 1.0)
        q2_in = -(np.pi - np.arccos(cos_knee))
        q1_in = _wrap(np.arctan2(z_t, r_t) + np.arccos(np.clip((f**2 + d**2 - t**2) / (2 * f * np.maximum(d, 1e-12)), -1.0, 1.0)))
        cands.append((np.clip(q1_in, lo[1], hi[1]), np.clip(q2_in, lo[2], hi[2])))
        for q1, q2 in cands:
            r = f * np.cos(q1) + t * np.cos(q1 + q2)
            z = f * np.sin(q1) + t * np.sin(q1 + q2)
            d2 = (r - r_t) ** 2 + (z - z_t) ** 2 + lateral2
            better = d2 < best_d2
            best_d2 = np.where(better, d2, best_d2)
            best_q[better] = np.stack([coxa, q1, q2], axis=-1)[better]
    return best_q


def _arc_clamp(a: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The angle in [lo, hi] nearest to ``a`` on the circle [rad] (hi - lo < 2 pi)."""
    mid = 0.5 * (lo + hi)
    return np.clip(mid + _wrap(np.asarray(a) - mid), lo, hi)


def _clamp(v: float, lo: float, hi: float) -> float:
    """``v`` limited to [lo, hi] (builtin min(max()) costs ten times more)."""
    return lo if v < lo else hi if v > hi else v


_TOL = 1e-9  # [rad] joint-limit tolerance of the reachability flag (round-off at the limits)


def neutral_feet(geom: LegGeometry, foot_radius_m: float, body_height_m: float, foot_ball_m: float) -> np.ndarray:
    """Neutral standing foot centres in the body frame (8, 3) [m].

    Each foot sits ``foot_radius_m`` out from its coxa axis along the leg's yaw, its ball touching
    the ground ``body_height_m`` below the coxa axes.
    """
    out = np.stack([np.cos(geom.yaw), np.sin(geom.yaw), np.zeros(8)], axis=-1) * foot_radius_m
    feet = geom.mount + out
    feet[:, 2] = geom.mount[:, 2] - body_height_m + foot_ball_m
    return feet


class Reach(NamedTuple):
    """Where each foot can stand at one height: a radial interval from its coxa axis and the coxa's angle range."""

    mount_xy: np.ndarray  # (8, 2) coxa axes in the body frame [m]
    yaw: np.ndarray  # (8,) leg directions at q_coxa = 0 [rad]
    r_min_m: float  # horizontal distance from the coxa axis [m]
    r_max_m: float
    coxa_lo: float  # [rad]
    coxa_hi: float


def planar_reach(geom: LegGeometry, foot_z_m: float, step_m: float = 0.001) -> Reach:
    """The reach of every leg for feet at body-frame height ``foot_z_m`` (legs share segments and limits).

    Sampled along a leg's direction with ``leg_ik``, so it is exactly the in-limit set at that height
    (to ``step_m``); the coxa turns the leg plane without changing it.
    """
    r = np.arange(0.0, geom.coxa + geom.femur + geom.tibia, step_m)
    one = geom._replace(mount=np.repeat(geom.mount[:1], len(r), axis=0), yaw=np.full(len(r), geom.yaw[0]))
    feet = one.mount + np.stack([r * np.cos(geom.yaw[0]), r * np.sin(geom.yaw[0]), np.full(len(r), foot_z_m)], axis=1)
    _, ok = leg_ik(one, feet)
    if not ok.any():
        raise ValueError(f"no foot position is reachable at height {foot_z_m} m")
    inside = r[ok]
    return Reach(geom.mount[:, :2].copy(), geom.yaw.copy(), float(inside.min()), float(inside.max()),
                 float(geom.lower[0]), float(geom.upper[0]))


def out_of_reach(reach: Reach, feet_xy: np.ndarray, legs: np.ndarray) -> np.ndarray:
    """(...,) bool: some foot of ``legs`` ((..., 8) bool, broadcast) at ``feet_xy`` (..., 8, 2), body frame, is out of ``reach``."""
    rel = np.asarray(feet_xy, dtype=float) - reach.mount_xy
    r = np.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2)
    bearing = _wrap(np.arctan2(rel[..., 1], rel[..., 0]) - reach.yaw)
    bad = (r < reach.r_min_m) | (r > reach.r_max_m) | (bearing < reach.coxa_lo) | (bearing > reach.coxa_hi)
    return np.any(bad & np.asarray(legs, dtype=bool), axis=-1)
