"""The drift bound through closures (slam/drift_bound.py): the one-hop path bound, computed in O(M)."""

from __future__ import annotations

import numpy as np

from slam.drift_bound import closure_drift


def brute_force(now: float, t: np.ndarray, closed_at: np.ndarray, closed_by: np.ndarray) -> np.ndarray:
    """min over the chain and every closure j of |now - c_j| + |t_j - t|, pair by pair."""
    out = np.maximum(now - t, 0.0)
    for tj, cj in zip(closed_at, closed_by):
        out = np.minimum(out, abs(now - cj) + np.abs(tj - t))
    return np.maximum(out, 0.0)


def test_the_sweep_equals_the_pairwise_minimum_on_random_graphs():
    rng = np.random.default_rng(3)
    for _ in range(200):
        m = int(rng.integers(1, 60))
        t = np.sort(rng.uniform(0.0, 500.0, m))  # submaps
        end = float(t[-1] + rng.uniform(0.0, 50.0))
        on = rng.random(m) < 0.3
        closed_at, closed_by = t[on], rng.uniform(t[on], end)
        now = float(rng.uniform(0.5 * end, end))  # a keyframe before some of the closures, too
        q = rng.uniform(-10.0, end + 10.0, int(rng.integers(1, 80)))  # any points of the chain, unsorted
        for pts in (t, q):
            np.testing.assert_allclose(closure_drift(now, pts, closed_at, closed_by),
                                       brute_force(now, pts, closed_at, closed_by), atol=1e-9)


def test_without_closures_the_bound_is_the_chain():
    t = np.array([0.0, 10.0, 40.0, 90.0])
    np.testing.assert_allclose(closure_drift(100.0, t, np.zeros(0), np.zeros(0)), [100.0, 90.0, 60.0, 10.0])


def test_a_ring_closed_each_lap_keeps_the_first_lap_within_a_lap_of_drift_of_the_robot():
    # a 100 m ring walked almost 3 times, a submap every 10 m; each submap was closed against when the robot
    # passed it again a lap (and two laps) later
    lap = 100.0
    t = np.arange(0.0, 3 * lap, 10.0)
    now = 3 * lap - 5.0
    closed = np.full(len(t), -np.inf)
    for j, tj in enumerate(t):
        passes = [tj + n * lap for n in (1, 2) if tj + n * lap <= now]
        if passes:
            closed[j] = max(passes)
    on = np.isfinite(closed)
    bound = closure_drift(now, t, t[on], closed[on])
    chain = now - t
    first = t < lap
    assert np.all(bound <= chain)
    # a first-lap submap is at most a lap of drift away through a closure, not the 205-295 m of its chain
    assert bound[first].max() <= lap
    assert chain[first].min() >= 2 * lap - 5.0
    # the submap at 80 m was passed at 280 m: 15 m of travel since, the same through its neighbour at 90 m
    np.testing.assert_allclose(bound[t == 80.0], [now - (80.0 + 2 * lap)])
