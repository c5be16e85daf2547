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


def window_residual(t: np.ndarray, pred: np.ndarray, est: np.ndarray) -> dict[str, float]:
    """Residual of one window: ticks ``t`` (T,) [s], predicted and estimated poses (T, 3) each.

    ``translation_m``: end-point distance of the two motions, both expressed from the window's first
    pose of the estimate; ``heading_rad``: signed (estimate minus prediction, CCW positive);
    ``along_m`` / ``lateral_m``: the translation split in the predicted direction of travel (negative
    along: the robot went less far than predicted, as against a wall or on ice); per metre (the
    prediction's path length, at least 0.1 m) and per second (the window's span).
    """
    t, pred, est = np.asarray(t, float), np.asarray(pred, float), np.asarray(est, float)
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    d_pred = se2.relative(pred[0], pred[-1])  # motion in the start body frame
    d_est = se2.relative(est[0], est[-1])
    err = d_est[:2] - d_pred[:2]
    pred_len = path_length_m(pred)
    heading = float(se2.wrap(d_est[2] - d_pred[2]))
    direction = d_pred[:2] / max(float(np.hypot(*d_pred[:2])), 1e-9)
    along = float(err @ direction) if np.hypot(*d_pred[:2]) > 1e-3 else 0.0
    trans = float(np.hypot(*err))
    return {
        "span_s": span,
        "pred_m": pred_len,
        "est_m": path_length_m(est),
        "translation_m": trans,
        "heading_rad": heading,
        "pred_turn_rad": float(d_pred[2]),
        "along_m": along,
        "lateral_m": float(np.sqrt(max(trans * trans - along * along, 0.0))),
        "translation_per_m": trans / max(pred_len, 0.1),
        "heading_per_m": abs(heading) / max(pred_len, 0.1),
        "translation_per_s": trans / span if span > 0 else 0.0,
        "heading_per_s": abs(heading) / span if span > 0 else 0.0,
    }
