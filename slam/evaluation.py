"""Trajectory accuracy: the relations metric of Kuemmerle et al. 2009 and absolute trajectory error.

Relations metric ("On measuring the accuracy of SLAM algorithms", Auton. Robots 2009): a relation
(t1, t2, z) is the true pose at t2 in the frame of the pose at t1. With P1, P2 the estimated poses at
t1 and t2, E = z^-1 (P1^-1 P2); we report mean and std of |t_E| [m] and |theta_E| [deg] over all
relations scored. Poses are looked up by timestamp: an exact match (within ``tolerance_s``) is used
as is; a stamp between two trajectory stamps is linearly interpolated (counted in ``interpolated``);
a stamp outside the trajectory is not scored (counted in ``missing``).
ATE: RMSE of the translation between poses associated by timestamp, optionally after the SE(2)
rigid alignment (Umeyama 1991 without scale) that minimises it; no alignment by default.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import se2
from slam.text_table import read_rows


class RelationsFormatError(ValueError):
    """A .relations file is malformed; the message names file and line."""


def read_relations(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read ``t1 t2 x y z roll pitch yaw`` lines -> t1 (R,), t2 (R,), relative poses (R, 3) [m, m, rad]."""
    a = read_rows(path, "t1 t2 x y z roll pitch yaw", RelationsFormatError, "relations file")
    if not len(a):
        raise RelationsFormatError(f"{path}: no relations")
    return a[:, 0], a[:, 1], np.stack([a[:, 2], a[:, 3], a[:, 7]], axis=1)


def _bracket(t: np.ndarray, query: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices (Q,) into sorted stamps ``t`` (at least one): the stamps before and after each query, and the nearer."""
    k = np.clip(np.searchsorted(t, query), 1, max(len(t) - 1, 1))
    lo, hi = k - 1, np.minimum(k, len(t) - 1)
    return lo, hi, np.where(np.abs(t[lo] - query) <= np.abs(t[hi] - query), lo, hi)


def poses_at(stamps: np.ndarray, poses: np.ndarray, query: np.ndarray, tolerance_s: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses (Q, 3) at ``query`` stamps; also boolean masks (Q,) found and interpolated.

    Stamps need not be sorted (Intel's are not). Not-found rows are NaN.
    """
    order = np.argsort(stamps, kind="stable")
    t, p = np.asarray(stamps, dtype=float)[order], np.asarray(poses, dtype=float)[order]
    query = np.asarray(query, dtype=float)
    lo, hi, nearest = _bracket(t, query)
    exact = np.abs(t[nearest] - query) <= tolerance_s
    inside = (query > t[0]) & (query < t[-1]) & ~exact
    out = np.full((len(query), 3), np.nan)
    out[exact] = p[nearest[exact]]
    if inside.any():
        a, b = lo[inside], hi[inside]
        f = ((query[inside] - t[a]) / np.maximum(t[b] - t[a], 1e-12))[:, None]
        delta = se2.relative(p[a], p[b])
        out[inside] = se2.compose(p[a], delta * f)  # linear in the local frame of the earlier pose
    return out, exact | inside, inside


def relations_error(stamps: np.ndarray, poses: np.ndarray, t1: np.ndarray, t2: np.ndarray, relations: np.ndarray, tolerance_s: float = 1e-3) -> dict:
    """Kuemmerle relations metric of a trajectory (stamps (N,), poses (N, 3)) -> dict of statistics."""
    p1, ok1, int1 = poses_at(stamps, poses, t1, tolerance_s)
    p2, ok2, int2 = poses_at(stamps, poses, t2, tolerance_s)
    ok = ok1 & ok2
    err = se2.relative(relations[ok], se2.relative(p1[ok], p2[ok]))  # z^-1 (P1^-1 P2)
    trans = np.hypot(err[:, 0], err[:, 1])
    rot = np.degrees(np.abs(err[:, 2]))
    stats = lambda v: (float(v.mean()), float(v.std())) if len(v) else (float("nan"), float("nan"))  # noqa: E731
    (tm, ts), (rm, rs) = stats(trans), stats(rot)
    return {
        "trans_mean": tm, "trans_std": ts, "rot_mean_deg": rm, "rot_std_deg": rs,
        "count": int(ok.sum()), "missing": int((~ok).sum()), "interpolated": int(((int1 | int2) & ok).sum()),
    }


def evaluate_relations_file(stamps: np.ndarray, poses: np.ndarray, path: str | Path) -> dict:
    """relations_error against a .relations file."""
    t1, t2, rel = read_relations(path)
    return relations_error(stamps, poses, t1, t2, rel)


def align_se2(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Rigid SE(2) transform (3,) minimising sum |T * source_k - target_k|^2 over points (K, 2)."""
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    s, t = source - mu_s, target - mu_t
    theta = np.arctan2(np.sum(s[:, 0] * t[:, 1] - s[:, 1] * t[:, 0]), np.sum(s[:, 0] * t[:, 0] + s[:, 1] * t[:, 1]))
    c, sn = np.cos(theta), np.sin(theta)
    return np.array([mu_t[0] - (c * mu_s[0] - sn * mu_s[1]), mu_t[1] - (sn * mu_s[0] + c * mu_s[1]), theta])


def absolute_trajectory_error(stamps: np.ndarray, poses: np.ndarray, gt_stamps: np.ndarray, gt_poses: np.ndarray, align: bool = False, max_dt_s: float = 0.01) -> dict:
    """ATE: translation RMSE [m] between estimate and ground truth associated by nearest stamp (<= max_dt_s)."""
    gt_stamps, gt_poses = np.asarray(gt_stamps, dtype=float), np.asarray(gt_poses, dtype=float)
    order = np.argsort(gt_stamps, kind="stable")
    gt_t, gt_p = gt_stamps[order], gt_poses[order]
    stamps = np.asarray(stamps, dtype=float)
    nearest = _bracket(gt_t, stamps)[2]
    ok = np.abs(gt_t[nearest] - stamps) <= max_dt_s
    if not ok.any():
        raise ValueError(f"no trajectory stamp within {max_dt_s} s of a ground-truth stamp")
    est, ref = np.asarray(poses, dtype=float)[ok, :2], gt_p[nearest[ok], :2]
    transform = align_se2(est, ref) if align else np.zeros(3)
    est = se2.transform_points(transform, est)
    d = np.linalg.norm(est - ref, axis=1)
    return {"rmse": float(np.sqrt(np.mean(d**2))), "mean": float(d.mean()), "max": float(d.max()), "count": int(ok.sum()), "alignment": transform.tolist()}
