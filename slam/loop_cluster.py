"""Wide loop closures are voted on before they are trusted: single-cluster pairwise consistency.

A match found in a wide search region (tens of metres: the graph's drift since its last closure is
large) can be a look-alike place, and one such closure, trusted, bends the whole map. So wide
candidates wait in a pool until several of them agree (Olson 2009's single-cluster graph
partitioning, Latif et al. 2013's RRR, Mangelson et al. 2018's pairwise consistency: right
closures agree with each other through the locally good odometry chain, wrong ones do not).

Each candidate implies a *correction*: the rigid motion of the map frame that would put its keyframe
where the match says, ``(submap pose * match) * keyframe pose^-1``. Two right candidates whose
keyframes (and submaps) are close along the chain imply the same correction up to the chain's local
drift between them; a wrong one (a look-alike corridor further on, another room) implies another.
The pool's largest set of pairwise consistent candidates is accepted once it holds ``min_size``
candidates on at least two *independent* submaps, spread over ``min_spread_m`` of travel. Submaps that
share scans (local SLAM keeps two active submaps, so each scan goes into two) are one piece of
evidence: a look-alike that fools one fools the other with the same scans. On the generated log
carmen-ring-004-x1 ten members on submaps 0 and 1 (the same scans) voted a 9.5 m false correction.
A match chosen by place recognition counts as evidence of its own (its Scan Context descriptor, built
from the keyframes around it, agreed as well): the hospital's last return closes on two neighbouring
submaps with such matches only.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

import se2


class WideCandidate(NamedTuple):
    """A wide-region match of keyframe ``k`` in submap ``s`` (found at keyframe travel ``travel_m``)."""

    k: int
    s: int
    pose_in_submap: np.ndarray  # (3,)
    information: np.ndarray  # (3, 3)
    correction: np.ndarray  # (3,) rigid motion of the map frame it implies (see module docstring)
    travel_m: float  # the keyframe's travel
    submap_travel_m: float  # the submap's travel
    score: float
    place: bool = False  # chosen by place recognition (its descriptor agreed too: evidence beyond the grid)


def implied_correction(submap_pose: np.ndarray, pose_in_submap: np.ndarray, keyframe_pose: np.ndarray) -> np.ndarray:
    """Map-frame motion (3,) that moves ``keyframe_pose`` (3,) to ``submap_pose * pose_in_submap``."""
    return se2.compose(se2.compose(submap_pose, pose_in_submap), se2.inverse(keyframe_pose))


def consistent(a: WideCandidate, b: WideCandidate, at: np.ndarray, tol_m: float, tol_rad: float,
               per_m: float) -> bool:
    """Do ``a`` and ``b`` imply the same correction, within tolerances that grow with the chain between them?

    ``at`` (2,): where the two corrections are compared (a lever arm: a heading difference moves far
    points more); tolerance tol_m / tol_rad plus ``per_m`` of the travel between the keyframes and
    between the submaps (the local chain's drift).
    """
    gap = abs(a.travel_m - b.travel_m) + abs(a.submap_travel_m - b.submap_travel_m)
    pa = se2.compose(a.correction, np.array([at[0], at[1], 0.0]))
    pb = se2.compose(b.correction, np.array([at[0], at[1], 0.0]))
    dth = abs(float(se2.wrap(a.correction[2] - b.correction[2])))
    return math.hypot(pa[0] - pb[0], pa[1] - pb[1]) <= tol_m + per_m * gap and dth <= tol_rad + per_m * gap / 10.0


def consistency_matrix(pool: list[WideCandidate], keyframe_xy: np.ndarray, tol_m: float, tol_rad: float,
                       per_m: float) -> np.ndarray:
    """(N, N) bool: ``consistent`` for every pair, compared at the midpoint of their keyframes (vectorised)."""
    corr = np.array([c.correction for c in pool], dtype=float).reshape(-1, 3)
    travel = np.array([c.travel_m for c in pool], dtype=float)
    sub = np.array([c.submap_travel_m for c in pool], dtype=float)
    xy = np.asarray(keyframe_xy, dtype=float).reshape(-1, 2)
    gap = np.abs(travel[:, None] - travel[None, :]) + np.abs(sub[:, None] - sub[None, :])
    mid = 0.5 * (xy[:, None, :] + xy[None, :, :])  # (N, N, 2)
    cos, sin = np.cos(corr[:, 2]), np.sin(corr[:, 2])

    def moved(a: np.ndarray, b: np.ndarray, axis: int) -> np.ndarray:  # correction of the row (axis 0) or column member
        c = cos[:, None] if axis == 0 else cos[None, :]
        s = sin[:, None] if axis == 0 else sin[None, :]
        t = corr[:, None, :] if axis == 0 else corr[None, :, :]
        return np.stack([t[..., 0] + c * a - s * b, t[..., 1] + s * a + c * b], axis=-1)

    d = moved(mid[..., 0], mid[..., 1], 0) - moved(mid[..., 0], mid[..., 1], 1)
    dth = np.abs(se2.wrap(corr[:, None, 2] - corr[None, :, 2]))
    ok = (np.hypot(d[..., 0], d[..., 1]) <= tol_m + per_m * gap) & (dth <= tol_rad + per_m * gap / 10.0)
    np.fill_diagonal(ok, True)
    return ok


def largest_consistent_set(pool: list[WideCandidate], keyframe_xy: np.ndarray, tol_m: float, tol_rad: float,
                           per_m: float) -> list[int]:
    """Indices of the largest set of pool members consistent with each other (greedy from each member).

    keyframe_xy (N, 2): each member's keyframe position (where the corrections are compared).
    Pools are small (tens), so the O(n^2) consistency matrix and a greedy clique per seed are cheap.
    """
    n = len(pool)
    if n == 0:
        return []
    ok = consistency_matrix(pool, keyframe_xy, tol_m, tol_rad, per_m)
    best: list[int] = []
    order = np.argsort(-ok.sum(axis=1), kind="stable")  # the most agreed-with first
    for seed in order:
        members = [int(seed)]
        agree = ok[:, seed].copy()  # agree[j]: ok[j, m] for every member m so far (one AND per member added)
        for j in order:
            if j != seed and agree[j]:
                members.append(int(j))
                agree &= ok[:, j]
        if len(members) > len(best):
            best = members
    return sorted(best)


def cluster_information(pool: list[WideCandidate], members: list[int], headings_rad: np.ndarray) -> np.ndarray:
    """Translation information (2, 2) of the members together, in the map frame.

    Each member's information is in its keyframe's frame (pose_graph.edge_errors); ``headings_rad``
    (len(pool),) are the keyframes' map headings. A cluster all along one featureless corridor has
    one small eigenvalue: its members may all have slid to the same look-alike place.
    """
    total = np.zeros((2, 2))
    for i in members:
        c, s = math.cos(headings_rad[i]), math.sin(headings_rad[i])
        rot = np.array([[c, -s], [s, c]])
        total += rot @ pool[i].information[:2, :2] @ rot.T
    return total


def independent_submaps(submaps: set[int] | list[int], spans: dict[int, tuple[int, int]] | None) -> int:
    """How many of ``submaps`` share no scan with each other: the most pairwise disjoint keyframe spans.

    ``spans`` maps a submap to the (first, last) keyframe inserted into it (a submap takes a contiguous
    run of keyframes); None counts every submap as independent. Greedy by span end (interval scheduling:
    optimal for the largest set of disjoint intervals).
    """
    subs = set(submaps)
    if spans is None:
        return len(subs)
    count, end = 0, -math.inf
    for first, last in sorted((spans[s] for s in subs), key=lambda fl: fl[1]):
        if first > end:
            count, end = count + 1, last
    return count


def accepted(pool: list[WideCandidate], members: list[int], min_size: int, min_spread_m: float,
             headings_rad: np.ndarray | None = None, min_information: float = 0.0,
             submap_spans: dict[int, tuple[int, int]] | None = None) -> bool:
    """A cluster is trusted if it has ``min_size`` members on at least two independent submaps (sharing no
    keyframe, see ``independent_submaps``; ``submap_spans`` None: any two) over ``min_spread_m`` of travel
    and, together, at least ``min_information`` translation information in every direction."""
    if len(members) < min_size:
        return False
    travel = [pool[i].travel_m for i in members]
    subs = {pool[i].s for i in members}
    place = {pool[i].s for i in members if pool[i].place}  # a place-recognised match carries its own evidence
    if independent_submaps(subs - place, submap_spans) + len(place) < 2 or max(travel) - min(travel) < min_spread_m:
        return False
    if min_information > 0 and headings_rad is not None:
        return float(np.linalg.eigvalsh(cluster_information(pool, members, headings_rad))[0]) >= min_information
    return True
