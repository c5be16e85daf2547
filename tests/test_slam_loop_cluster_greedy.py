"""largest_consistent_set's one-AND-per-member greedy against the formulation it replaced (a row test per pair)."""

from __future__ import annotations

import numpy as np

from slam.loop_cluster import WideCandidate, consistency_matrix, largest_consistent_set


def old_largest_consistent_set(pool: list[WideCandidate], xy: np.ndarray, tol_m: float, tol_rad: float,
                               per_m: float) -> list[int]:
    """The session-3 code: for each seed, add each member consistent with all members so far."""
    if not pool:
        return []
    ok = consistency_matrix(pool, xy, tol_m, tol_rad, per_m)
    best: list[int] = []
    order = np.argsort(-ok.sum(axis=1), kind="stable")
    for seed in order:
        members = [int(seed)]
        for j in order:
            if j != seed and ok[j, members].all():
                members.append(int(j))
        if len(members) > len(best):
            best = members
    return sorted(best)


def test_the_greedy_set_is_the_old_one_on_random_pools_with_two_competing_corrections() -> None:
    rng = np.random.default_rng(0)
    for _ in range(60):
        n = int(rng.integers(1, 40))
        pool = [WideCandidate(0, int(rng.integers(3)), np.zeros(3), np.eye(3),
                              rng.normal(0.0, [0.3, 0.3, 0.03]) + (rng.random() < 0.5) * np.array([2.0, 0.0, 0.1]),
                              float(rng.uniform(0, 30)), float(rng.uniform(0, 30)), 0.5) for _ in range(n)]
        xy = rng.normal(0.0, 5.0, (n, 2))
        new = largest_consistent_set(pool, xy, 0.3, np.deg2rad(2.0), 0.01)
        assert new == old_largest_consistent_set(pool, xy, 0.3, np.deg2rad(2.0), 0.01)
        # the set is a clique of the consistency relation and maximal: no member left out agrees with all of it
        ok = consistency_matrix(pool, xy, 0.3, np.deg2rad(2.0), 0.01)
        assert ok[np.ix_(new, new)].all()
        assert not any(ok[i, new].all() for i in range(n) if i not in new)
