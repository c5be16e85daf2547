"""The shadow twin's window thresholds follow how much the predicted motion changes in the window."""

import numpy as np
import pytest

from spider.twin.alarm import Thresholds, over, scores, window_thresholds
from spider.twin.residual import twist_changes, window_residual

TICK_S = 0.02


def path(twists: list[tuple[float, float, float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Stamps and poses (T, 3) of a body driven by (duration [s], vx, vy, wz) segments, integrated at 50 Hz."""
    t, pose, out, stamps = 0.0, np.zeros(3), [], []
    for duration, vx, vy, wz in twists:
        for _ in range(int(round(duration / TICK_S))):
            out.append(pose.copy())
            stamps.append(t)
            c, s = np.cos(pose[2]), np.sin(pose[2])
            pose = pose + TICK_S * np.array([c * vx - s * vy, s * vx + c * vy, wz])
            t += TICK_S
    return np.array(stamps), np.array(out)


def test_a_steady_walk_has_no_twist_change_a_reversal_has_its_speed_step():
    t, p = path([(5.0, 0.15, 0.0, 0.2)])  # a constant curve
    dv, dw = twist_changes(t, p)
    assert dv < 1e-3 and dw < 1e-3
    t, p = path([(2.5, 0.1, 0.0, 0.0), (2.5, -0.1, 0.0, 0.0)])  # forward then back
    dv, dw = twist_changes(t, p)
    assert dv == pytest.approx(0.2, abs=0.02) and dw < 1e-3
    t, p = path([(2.5, 0.0, 0.0, 0.4), (2.5, 0.0, 0.0, -0.4)])  # a turn in place reversed
    dv, dw = twist_changes(t, p)
    assert dw == pytest.approx(0.8, abs=0.05) and dv < 0.02


def test_thresholds_are_tight_in_a_steady_window_and_capped_in_an_unsteady_one():
    th = Thresholds()
    steady = {"pred_m": 0.7, "pred_dv": 0.0, "pred_dw": 0.0}
    assert window_thresholds(steady, th) == (th.steady_heading_rad, th.lateral_m, th.steady_shortfall_m)
    unsteady = {"pred_m": 0.7, "pred_dv": 2.0, "pred_dw": 2.0}
    assert window_thresholds(unsteady, th) == (th.heading_rad, th.lateral_m, th.shortfall_m)
    slow = {"pred_m": 0.1, "pred_dv": 0.0, "pred_dw": 0.0}  # under steady_min_m: the caps
    assert window_thresholds(slow, th) == (th.heading_rad, th.lateral_m, th.shortfall_m)
    assert window_thresholds({"pred_m": 0.7}, th) == (th.heading_rad, th.lateral_m, th.shortfall_m)  # unknown: caps


def test_a_small_steady_turn_is_over_only_in_a_steady_window():
    """0.8 deg of unexplained turn in 5 s on a steady curve (a weak leg): over when the turn rate held,
    under when the window held a turn reversed (the estimator's own heading error there is as large)."""
    th = Thresholds()
    t, pred = path([(5.0, 0.15, 0.0, 0.1)])
    est = pred.copy()
    est[:, 2] += 0.014 * (t - t[0]) / (t[-1] - t[0])
    res = window_residual(t, pred, est)
    res["pred_dv"], res["pred_dw"] = twist_changes(t, pred)
    assert over(res, th), scores(res, th)
    res["pred_dw"] = 0.5  # the same residual in a window with a turn reversal in it
    assert not over(res, th), scores(res, th)
