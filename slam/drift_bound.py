"""How far apart the robot and each old submap can have drifted, through the loop closures already made.

Odometry and scan matching drift with the distance travelled, so the relative error between the robot
(travel ``now``) and a submap (travel ``t_s``) is bounded by the travel along any path between them in
the pose graph: the chain itself (``now - t_s``), or back along the chain to a keyframe that was closed
against some submap j (``now - c_j``), across that closure, and along the chain from j to s
(``|t_j - t_s|``). A building walked round and round is closed every few metres, so its submaps stay
within a few metres of drift of the robot however long ago they were made; the bound through the last
closure alone (GlobalSlam.drift_travel) cannot see that. One hop is taken, not the shortest path over
the whole graph: it is a 1-D distance transform over the submaps in travel order, O(M) per query.
"""

from __future__ import annotations

import numpy as np


def closure_drift(now: float, submap_travel: np.ndarray, closed_travel: np.ndarray) -> np.ndarray:
    """Drift travel (M,) [m] between the robot at ``now`` and each submap, through at most one closure.

    submap_travel: (M,) travel of each submap, non-decreasing (the order submaps are finished in);
    closed_travel: (M,) travel of the newest keyframe closed against each submap, -inf if none.
    Returns min(now - t_s, min_j (now - c_j) + |t_j - t_s|), at least 0.
    """
    t = np.asarray(submap_travel, dtype=float)
    chain = np.maximum(now - t, 0.0)
    if len(t) == 0:
        return chain
    a = now - np.asarray(closed_travel, dtype=float)  # +inf where never closed
    below = np.minimum.accumulate(a - t) + t  # through a closed submap at or before s: a_j + t_s - t_j
    above = np.minimum.accumulate((a + t)[::-1])[::-1] - t  # ... at or after s: a_j + t_j - t_s
    return np.maximum(np.minimum(chain, np.minimum(below, above)), 0.0)
