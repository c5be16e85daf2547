"""Predicted vs estimated motion over a rolling window: plain functions over (T, 3) pose arrays.

The shadow's prediction drifts from the estimate for reasons that are nobody's fault (a model is
not the robot, SLAM jitters), so the twin compares MOTION, not poses: both paths are re-anchored at
the window's first tick (the prediction is composed onto the estimator's pose there), and the
residual is how far the two ends are apart after the window (translation [m], heading [rad]),
also per metre walked (the prediction's path length) and per second.
"""

from __future__ import annotations

import numpy as np

import se2


def anchored_path(pred: np.ndarray, est0: np.ndarray) -> np.ndarray:
    """The predicted path (T, 3) re-anchored: its first pose moved onto ``est0`` (3,), its shape kept."""
    pred = np.asarray(pred, dtype=float)
    return se2.compose(np.asarray(est0, dtype=float), se2.relative(pred[0], pred)) if len(pred) else pred


def path_length_m(poses: np.ndarray) -> float:
    """Length of the xy polyline (T, 3) [m]."""
    p = np.asarray(poses, dtype=float)
    return float(np.sum(np.hypot(*np.diff(p[:, :2], axis=0).T))) if len(p) > 1 else 0.0


def window_residual(t: np.ndarray, pred: np.ndarray, est: np.ndarray, turn_gain: float = 1.0) -> dict[str, float]:
    """Residual of one window: stamps ``t`` (T,) [s], predicted and estimated poses (T, 3) at them.

    ``turn_gain`` scales the predicted turn before it is compared: the nominal twin turns a fixed
    fraction more than the robot and its estimator do (a model is not the robot), and without the
    gain that scale error is the largest part of the nominal heading residual (see alarm.Thresholds).

    Both motions are expressed from their own first pose (re-anchored), and the residual series
    e(t) = estimated - predicted motion (x, y in the window's start frame, heading unwrapped) is
    fitted with a straight line: ``heading_rad``, ``along_m``, ``lateral_m`` and ``translation_m`` are its
    slope times the window's span. Why a fit and not the end points: SLAM's pose jitters scan to scan
    (up to 0.04 rad while turning, measured), and the end-point difference carries two of those
    jitters where the slope averages every scan of the window; damage, a slip or a wall is a drift
    that keeps growing, which is what a slope measures. ``along_m`` is in the predicted direction of
    travel (negative: the robot went less far than predicted, as against a box or on ice),
    ``lateral_m`` across it; per metre (the prediction's path length, at least 0.1 m) and per second.
    The end-point values are kept beside them (``*_end``) for display.
    """
    t, pred, est = np.asarray(t, float), np.asarray(pred, float), np.asarray(est, float)
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    rp = se2.relative(pred[0], pred)  # (T, 3) motion since the window's start, in its start frame
    re = se2.relative(est[0], est)
    e = np.column_stack([re[:, :2] - rp[:, :2], np.unwrap(re[:, 2]) - float(turn_gain) * np.unwrap(rp[:, 2])])
    if len(t) >= 3 and span > 0:
        tc = t - t.mean()
        drift = (tc @ (e - e.mean(axis=0))) / float(tc @ tc) * span  # (3,) least-squares slope x span
    else:
        drift = e[-1] if len(e) else np.zeros(3)
    d_pred = rp[-1, :2]
    pred_len = path_length_m(pred)
    moved = float(np.hypot(*d_pred))
    direction = d_pred / moved if moved > 1e-3 else np.array([1.0, 0.0])
    along = float(drift[:2] @ direction) if moved > 1e-3 else 0.0
    trans = float(np.hypot(*drift[:2]))
    heading = float(drift[2])
    return {
        "span_s": span,
        "pred_m": pred_len,
        "est_m": path_length_m(est),
        "translation_m": trans,
        "heading_rad": heading,
        "pred_turn_rad": float(rp[-1, 2]),
        "along_m": along,
        "lateral_m": float(np.sqrt(max(trans * trans - along * along, 0.0))),
        "translation_end_m": float(np.hypot(*e[-1, :2])),
        "heading_end_rad": float(e[-1, 2]),
        "translation_per_m": trans / max(pred_len, 0.1),
        "heading_per_m": abs(heading) / max(pred_len, 0.1),
        "translation_per_s": trans / span if span > 0 else 0.0,
        "heading_per_s": abs(heading) / span if span > 0 else 0.0,
    }


def twist_changes(t: np.ndarray, poses: np.ndarray, block_s: float = 0.5) -> tuple[float, float]:
    """How unsteady a path (T, 3) at stamps ``t`` is: the summed change of its block twists.

    The path is cut into ``block_s`` blocks; each block's twist (vx, vy in its start frame [m/s], wz
    [rad/s]) is differenced with the next one's. Returns (dv, dw): the summed |change| of the
    translational twist (|dvx| + |dvy|) [m/s] and of the turn rate [rad/s]. A steady walk, straight
    or on a constant curve, gives about 0; a start, a stop or a reversal gives about its speed step.
    Why: the estimator's error over a window grows with how much the motion changes in it (SLAM lags
    a change of motion by up to a scan), so the thresholds grow with this (spider/twin/alarm.py).
    """
    t, poses = np.asarray(t, float), np.asarray(poses, float)
    if len(t) < 3 or t[-1] - t[0] < 2 * block_s:
        return 0.0, 0.0
    edges = np.arange(t[0], t[-1] + 1e-9, block_s)
    k = np.searchsorted(t, edges - 1e-9)
    k = np.unique(np.minimum(k, len(t) - 1))
    a, b = poses[k[:-1]], poses[k[1:]]
    dt = (t[k[1:]] - t[k[:-1]])[:, None]
    tw = se2.relative(a, b) / np.maximum(dt, 1e-6)
    if len(tw) < 2:
        return 0.0, 0.0
    d = np.abs(np.diff(tw, axis=0))
    return float(d[:, 0].sum() + d[:, 1].sum()), float(d[:, 2].sum())
