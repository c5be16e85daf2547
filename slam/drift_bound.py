"""How far apart the robot and each old submap can have drifted, through the loop closures already made.

Odometry and scan matching drift with the distance travelled, so the relative error between the robot
(travel ``now``) and a submap (travel ``t_s``) is bounded by the travel along any path between them in
the pose graph: the chain itself (``now - t_s``), or back along the chain to a keyframe that was closed
against some submap j (``now - c_j``), across that closure, and along the chain from j to s
(``|t_j - t_s|``). A building walked round and round is closed every few metres, so its submaps stay
within a few metres of drift of the robot however long ago they were made; the bound through the last
closure alone (GlobalSlam.drift_travel) cannot see that. One hop is taken, not the shortest path over
the whole graph: a 1-D distance transform over the closed submaps in travel order (two running minima),
read at each query point by binary search, O((J + Q) log J).
"""

from __future__ import annotations

import numpy as np


def closure_drift(now: float, travel: np.ndarray, closed_at: np.ndarray, closed_by: np.ndarray) -> np.ndarray:
    """Drift travel (Q,) [m] between the robot at ``now`` and points of the chain at ``travel`` (Q,), through
    at most one closure.

    closed_at: (J,) travel of the submaps closed against, non-decreasing; closed_by: (J,) travel of the
    newest keyframe closed against each. Returns min(now - t, min_j |now - c_j| + |t_j - t|), at least 0.
    """
    t = np.asarray(travel, dtype=float)
    chain = np.maximum(now - t, 0.0)
    tj = np.asarray(closed_at, dtype=float)
    if len(tj) == 0 or len(t) == 0:
        return chain
    a = np.abs(now - np.asarray(closed_by, dtype=float))  # (a keyframe in the past reaches later closures forward)
    below = np.minimum.accumulate(a - tj)  # best a_j - t_j over closed submaps at or before each
    above = np.minimum.accumulate((a + tj)[::-1])[::-1]  # best a_j + t_j at or after each
    i = np.searchsorted(tj, t, side="right")  # closed submaps [0, i) are at or before t
    out = chain.copy()
    has_below = i > 0
    out[has_below] = np.minimum(out[has_below], below[i[has_below] - 1] + t[has_below])
    has_above = i < len(tj)
    out[has_above] = np.minimum(out[has_above], above[i[has_above]] - t[has_above])
    return np.maximum(out, 0.0)
