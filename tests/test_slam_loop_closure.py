"""Global SLAM's loop closures on real submaps of the synthetic world (tests/slam_synthetic.py).

Local SLAM is replaced by a drifting chain of keyframe poses (as a front end that drifts along its
way would report them): submaps are built from exact ray-cast scans inserted at those drifted poses,
so every submap is locally right and the loop is a metre or more off when the robot comes back.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import se2
from slam import SlamConfig
from slam.global_slam import GlobalSlam
from slam.local_slam import LocalResult
from slam.preprocess import voxel_filter
from slam.submap import Submap
from slam_synthetic import loop_path, make_world, raycast

SPACING_M = 0.25  # keyframe spacing along the path
PER_SUBMAP, OVERLAP = 20, 5  # keyframes per submap; consecutive submaps share OVERLAP keyframes


def drifting_run(laps: float, scale: float, yaw_per_m: float, turn_scale: float = 1.0, seed: int = 0):
    """Keyframes along loop_path for ``laps`` laps; local poses from increments scaled by ``scale``, turns
    by ``turn_scale`` (a gyro's scale error), with a yaw drift of ``yaw_per_m``.

    Returns (truth (N, 3), local poses (N, 3), body-frame points per keyframe).
    """
    rng = np.random.default_rng(seed)
    occ, origin = make_world()
    speed = 0.4
    t = 1.0 + np.arange(int(laps * 31.0 / SPACING_M)) * SPACING_M / speed  # past the 2 s ramp's slow start
    truth = loop_path(t, speed)
    local = [truth[0].copy()]
    for a, b in zip(truth[:-1], truth[1:]):
        d = se2.relative(a, b)
        dist = math.hypot(d[0], d[1])
        local.append(se2.compose(local[-1], np.array([scale * d[0], scale * d[1], turn_scale * d[2] + yaw_per_m * dist])))
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    points = []
    for pose in truth:
        r = raycast(occ, origin, pose, angles, 12.0) + rng.normal(0.0, 0.01, len(angles))
        ok = np.isfinite(r)
        points.append(np.column_stack([r[ok] * np.cos(angles[ok]), r[ok] * np.sin(angles[ok])]))
    return truth, np.array(local), points


def run_global(local: np.ndarray, points: list[np.ndarray], inject=None, loop_closure=None) -> GlobalSlam:  # noqa: ANN001
    """Feed GlobalSlam as local SLAM would; ``inject(glob, k)`` is called after keyframe k is added.

    loop_closure: a LoopClosureConfig (default the spider preset's)."""
    cfg = SlamConfig.for_lidar_360()
    if loop_closure is not None:
        cfg = cfg.with_changes(loop_closure=loop_closure)
    glob = GlobalSlam(cfg.loop_closure)
    active: list[Submap] = []
    count = 0
    for k, pose in enumerate(local):
        new = None
        if k % (PER_SUBMAP - OVERLAP) == 0:
            new = Submap(count, pose, cfg.front_end.resolution_m, cfg.submap.hit_probability, cfg.submap.miss_probability,
                         cfg.submap.min_probability, cfg.submap.max_probability)
            count += 1
            active.append(new)
        for sm in active:
            sm.insert(pose, points[k])
        finished = None
        if active[0].num_scans >= PER_SUBMAP:
            finished = active.pop(0)
            finished.finish()
        glob.add(LocalResult(float(k), pose.copy(), 1.0, True, tuple(sm.index for sm in active) +
                             ((finished.index,) if finished is not None else ()), new, finished),
                 voxel_filter(points[k], 0.05))
        if inject is not None:
            inject(glob, k)
    glob.optimize(cfg.loop_closure.final_iterations)
    return glob


def ate(glob: GlobalSlam, truth: np.ndarray) -> float:
    poses = glob.keyframe_poses()
    return float(np.sqrt(np.mean(np.sum((poses[:, :2] - truth[:, :2]) ** 2, axis=1))))


@pytest.fixture(scope="module")
def big_drift():
    """1.3 laps (40 m), turns 3 % too large and 0.05 deg/m yaw drift: 1.2 m and 10 deg off when the start comes back."""
    return drifting_run(1.3, 1.0, np.deg2rad(0.05), 1.03)


def _turn_config(on: bool):  # noqa: ANN202
    """The spider preset's loop closure, with the search windows from the closures' drift bound on or off."""
    import dataclasses

    return dataclasses.replace(SlamConfig.for_lidar_360().loop_closure, window_from_closures=on)


@pytest.mark.parametrize("from_closures", [False, True])
def test_a_loop_with_over_a_metre_of_drift_is_found_and_closed(big_drift, from_closures):
    truth, local, points = big_drift
    lap = int(31.0 / SPACING_M)
    drift = np.hypot(*(local[lap, :2] - truth[lap, :2]))
    assert drift >= 1.0, f"the chain is only {drift:.2f} m off after a lap"
    chain_ate = float(np.sqrt(np.mean(np.sum((local[:, :2] - truth[:, :2]) ** 2, axis=1))))
    glob = run_global(local, points, loop_closure=_turn_config(from_closures))
    assert glob.loop_closures >= 3
    err = ate(glob, truth)
    assert err <= 0.08 and err < 0.2 * chain_ate, f"ATE {err:.3f} m (chain alone {chain_ate:.3f} m)"


@pytest.mark.parametrize("from_closures", [False, True])
def test_an_injected_closure_between_look_alike_corridors_is_rejected_and_does_not_bend_the_map(big_drift, from_closures):
    truth, local, points = big_drift
    lap = int(31.0 / SPACING_M)
    # the second pass along the bottom corridor (heading 0) is told it is 1.2 m further along it (a repeated
    # door), and a keyframe in the top corridor is told it is in the bottom one: both against first-lap submaps
    k_shift = lap + 8
    k_swap = next(k for k in range(lap) if truth[k, 1] > 9.3 and abs(truth[k, 0] - 8.0) < 0.2)
    wrong = {}

    def inject(glob: GlobalSlam, k: int) -> None:
        if k == k_shift:
            s = 1  # a first-lap submap of the bottom corridor
            fake = se2.compose(truth[k], np.array([1.2, 0.0, 0.0]))
            wrong["shift"] = glob.add_constraint(s, k, se2.relative(true_submap_pose(s), fake))
        if k == max(k_shift, k_swap) + 2:
            fake = np.array([truth[k_swap, 0], 2.5, truth[k_swap, 2]])  # same place along, other corridor
            wrong["swap"] = glob.add_constraint(2, k_swap, se2.relative(true_submap_pose(2), fake))

    def true_submap_pose(s: int) -> np.ndarray:
        k0 = s * (PER_SUBMAP - OVERLAP)  # the keyframe that started it (submap frames: start's x, y, yaw 0)
        start = se2.compose(truth[k0], se2.relative(local[k0], np.array([local[k0, 0], local[k0, 1], 0.0])))
        return start

    glob = run_global(local, points, inject, loop_closure=_turn_config(from_closures))
    assert set(wrong) == {"shift", "swap"}
    active = glob.graph.active
    assert not active[wrong["shift"]] and not active[wrong["swap"]], "a wrong closure is still on"
    assert glob.rejected_closures >= 2
    assert glob.loop_closures >= 3  # the right closures stay
    err = ate(glob, truth)
    assert err <= 0.08, f"ATE {err:.3f} m with the wrong closures"


def test_the_search_windows_follow_the_closures_not_the_chain_on_laps_walked_again():
    """3.3 laps of a 31 m ring: with the bound through closures, the submaps searched on the last lap get the
    windows of the travel since their last optimised closure, not of the 70-100 m of chain (5 cm/m up to the
    5 m cap, 0.3 deg/m up to 30 deg), and the loop closes as well."""
    from slam.loop_closure import LoopClosureSearch

    laps = 3.3
    truth, local, points = drifting_run(laps, 1.0, np.deg2rad(0.05), 1.03, seed=1)
    windows: dict[bool, list[tuple[float, float]]] = {}
    real = LoopClosureSearch.search_many

    def recording(self, jobs):  # noqa: ANN001, ANN202 - passes through, notes the normal tier's windows
        windows[current].extend((args[3], float(np.degrees(args[4]))) for kind, args in jobs if kind == "search")
        return real(self, jobs)

    errors = {}
    for current in (False, True):
        windows[current] = []
        LoopClosureSearch.search_many = recording
        try:
            glob = run_global(local, points, loop_closure=_turn_config(current))
        finally:
            LoopClosureSearch.search_many = real
        errors[current] = ate(glob, truth)
        assert glob.loop_closures >= 30
    last = {c: np.array(w[int(len(w) * (1 - 1 / laps)):]) for c, w in windows.items()}  # the last lap's searches
    chain, closures = last[False], last[True]
    assert chain[:, 1].max() >= 25.0, "the chain's window should reach the heading cap on the last lap"
    for col in (0, 1):  # metres, degrees
        assert closures[:, col].mean() < 0.7 * chain[:, col].mean(), (col, closures[:, col].mean(), chain[:, col].mean())
        assert closures[:, col].max() < 0.6 * chain[:, col].max(), (col, closures[:, col].max(), chain[:, col].max())
    assert errors[True] <= 0.08 and errors[True] <= errors[False] + 0.01, errors


def test_a_long_range_scan_reaching_past_the_submap_is_accepted_by_its_overlap_and_a_wrong_place_is_not():
    import dataclasses

    from slam.loop_closure import LoopClosureSearch

    occ, origin = make_world()
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    cfg = SlamConfig.for_lidar_360()

    def body_points(pose: np.ndarray, max_range: float) -> np.ndarray:
        r = raycast(occ, origin, pose, angles, max_range)
        ok = np.isfinite(r)
        return np.column_stack([r[ok] * np.cos(angles[ok]), r[ok] * np.sin(angles[ok])])

    here = np.array([3.0, 2.5, 0.0])
    sm = Submap(0, here, cfg.front_end.resolution_m, cfg.submap.hit_probability, cfg.submap.miss_probability,
                cfg.submap.min_probability, cfg.submap.max_probability)
    for dx in np.linspace(-0.5, 0.5, 15):  # a short-range submap: only walls within 4 m are known
        sm.insert(here + [dx, 0.0, 0.0], body_points(here + [dx, 0.0, 0.0], 4.0))
    sm.finish()
    scan = body_points(here, 12.0)  # the same place seen with long range: most points beyond the submap
    guess = se2.relative(sm.local_pose, here) + np.array([0.3, -0.2, np.deg2rad(3.0)])
    plain = LoopClosureSearch(cfg.loop_closure)
    assert not plain.search(sm, scan, guess, 0.6, np.deg2rad(8.0), 0.55).found  # its raw score is low
    lc = dataclasses.replace(cfg.loop_closure, overlap_search_min_score=0.2)
    res = LoopClosureSearch(lc).search(sm, scan, guess, 0.6, np.deg2rad(8.0), 0.55, overlap=True)
    assert res.found
    np.testing.assert_allclose(res.pose[:2], se2.relative(sm.local_pose, here)[:2], atol=0.05)
    elsewhere = body_points(np.array([13.0, 9.0, 2.0]), 12.0)  # another place: no overlap that scores
    assert not LoopClosureSearch(lc).search(sm, elsewhere, guess, 0.6, np.deg2rad(8.0), 0.55, overlap=True).found


# --- the wide tier (slam/loop_cluster.py): a search region following the drift since the last closure, voted on


def _wide_config(**changes):  # noqa: ANN003, ANN202
    """The spider preset's loop closure with the wide tier on and the normal window capped at 0.5 m, so
    a loop 1.5 m off (a stand-in, at this world's scale, for the hospital's 7-48 m against the 5 m cap) is
    beyond the normal search (it closes it in part: ATE 0.27 m against the chain's 0.72 m)."""
    import dataclasses

    base = SlamConfig.for_lidar_360().loop_closure
    return dataclasses.replace(base, **{"max_linear_window_m": 0.5, "wide_max_linear_window_m": 60.0, **changes})


def test_the_wide_tier_closes_a_loop_beyond_the_normal_window_and_the_normal_tier_alone_does_not(big_drift):
    truth, local, points = big_drift
    lap = int(31.0 / SPACING_M)
    assert np.hypot(*(local[lap, :2] - truth[lap, :2])) >= 1.0
    chain_ate = float(np.sqrt(np.mean(np.sum((local[:, :2] - truth[:, :2]) ** 2, axis=1))))
    without = run_global(local, points, loop_closure=_wide_config(wide_max_linear_window_m=0.0))
    assert ate(without, truth) > 0.2, "the normal window alone should not close this loop"
    glob = run_global(local, points, loop_closure=_wide_config(max_submaps_per_node=0))  # the wide tier alone
    assert glob.wide_clusters >= 1 and glob.wide_closures >= 3
    err = ate(glob, truth)
    assert err <= 0.08 and err < 0.2 * chain_ate, f"ATE {err:.3f} m (chain alone {chain_ate:.3f} m)"


@pytest.mark.parametrize("place_searches", [0, 2])
def test_a_look_alike_wide_candidate_is_voted_out_and_never_enters_the_graph(big_drift, place_searches):
    """A wrong wide match (the second pass told it is 1.5 m further along the bottom corridor, a repeated
    door) is put in the pool at several keyframes: it agrees with no right match, so it is never trusted;
    also with place recognition adding its low-score (0.36) matches to the pool."""
    from slam.loop_cluster import WideCandidate, implied_correction

    truth, local, points = big_drift
    lap = int(31.0 / SPACING_M)
    injected = []

    def inject(glob: GlobalSlam, k: int) -> None:
        if lap + 2 <= k <= lap + 10 and k % 4 == 0 and 1 in glob.submaps and glob.submaps[1].finished:
            k0 = 1 * (PER_SUBMAP - OVERLAP)
            sm_true = se2.compose(truth[k0], se2.relative(local[k0], np.array([local[k0, 0], local[k0, 1], 0.0])))
            fake = se2.relative(sm_true, se2.compose(truth[k], np.array([1.5, 0.0, 0.0])))
            pose = glob.keyframe_pose(k)
            glob._pool.append(WideCandidate(k, 1, fake, glob.info_loop, implied_correction(glob.submap_pose(1), fake, pose),
                                            glob.node_travel[k], glob.submap_travel[1], 0.9))
            injected.append(k)

    glob = run_global(local, points, inject, _wide_config(max_submaps_per_node=0, place_searches_per_node=place_searches,
                                                          place_window_m=2.0, place_max_range_m=12.0,
                                                          place_seed_window_m=4.0, place_min_score=0.36))
    assert len(injected) >= 2
    assert (glob.place_searches > 0) == (place_searches > 0)
    trusted = {(m[0], m[1]) for entry in glob.log for m in entry[2]}
    assert not any((k, 1) in trusted for k in injected), "a look-alike candidate was trusted"
    assert glob.wide_clusters >= 1
    assert ate(glob, truth) <= 0.08


def test_the_vote_needs_agreeing_members_on_two_submaps_and_information_across_both_axes():
    from slam.loop_cluster import WideCandidate, accepted, largest_consistent_set

    info_x = np.diag([400.0, 0.0, 1000.0])  # pins body x only (a corridor along body y)
    info = np.diag([400.0, 400.0, 1000.0])
    right = np.array([2.0, -3.0, np.deg2rad(10.0)])
    pool = [WideCandidate(k, s, np.zeros(3), info, right + np.array([0.02 * k, -0.01 * k, 0.0]), float(k), 0.0, 0.5)
            for k, s in [(0, 3), (1, 4), (2, 4)]]
    pool.append(WideCandidate(3, 4, np.zeros(3), info, right + np.array([1.5, 0.0, 0.0]), 3.0, 0.0, 0.6))  # look-alike
    xy = np.array([[float(k), 0.0] for k in range(4)])
    members = largest_consistent_set(pool, xy, 0.3, np.deg2rad(2.0), 0.01)
    assert members == [0, 1, 2]
    headings = np.zeros(4)
    assert accepted(pool, members, 3, 1.0, headings, 400.0)
    assert not accepted(pool, members[:2], 3, 1.0, headings, 400.0)  # too few
    same_submap = [p._replace(s=4) for p in pool]
    assert not accepted(same_submap, members, 3, 1.0, headings, 400.0)  # one submap only
    corridor = [p._replace(information=info_x) for p in pool]
    assert not accepted(corridor, members, 3, 1.0, headings, 400.0)  # all could slide along the corridor


def test_the_wide_search_finds_a_pose_metres_off_and_skips_a_window_off_the_grid():
    from slam.loop_closure import LoopClosureSearch

    occ, origin = make_world()
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    cfg = SlamConfig.for_lidar_360()
    here = np.array([3.0, 2.5, 0.0])

    def body_points(pose: np.ndarray) -> np.ndarray:
        r = raycast(occ, origin, pose, angles, 12.0)
        ok = np.isfinite(r)
        return np.column_stack([r[ok] * np.cos(angles[ok]), r[ok] * np.sin(angles[ok])])

    sm = Submap(0, here, cfg.front_end.resolution_m, cfg.submap.hit_probability, cfg.submap.miss_probability,
                cfg.submap.min_probability, cfg.submap.max_probability)
    for dx in np.linspace(-0.5, 0.5, 15):
        sm.insert(here + [dx, 0.0, 0.0], body_points(here + [dx, 0.0, 0.0]))
    sm.finish()
    true = np.array([2.5, 8.5, 0.4])  # the left corridor, 6 m from where the submap was built
    scan = body_points(true)
    truth_in_submap = se2.relative(sm.local_pose, true)
    guess = truth_in_submap + np.array([4.0, -3.5, np.deg2rad(-12.0)])  # 5.3 m and 12 deg off
    search = LoopClosureSearch(cfg.loop_closure)
    assert not search.search(sm, scan, guess, 1.5, np.deg2rad(15.0), 0.3, voxel_filter(scan, 0.1)).found  # a normal window
    res = search.search_wide(sm, scan, guess, 8.0, np.deg2rad(15.0), 0.3, voxel_filter(scan, 0.1))
    assert res.found
    np.testing.assert_allclose(res.pose[:2], truth_in_submap[:2], atol=0.05)
    assert abs(se2.wrap(res.pose[2] - truth_in_submap[2])) < np.deg2rad(0.5)
    far_off = truth_in_submap + np.array([60.0, 0.0, 0.0])  # the whole window beyond the grid
    assert not search.search_wide(sm, scan, far_off, 20.0, np.deg2rad(15.0), 0.0).found


def test_scan_context_recognises_a_place_from_another_heading_and_gives_the_turn():
    """The descriptor of a place seen 0.3 m away and turned 70 deg ranks that place among the best two of
    the lap's 62 places (the ring key prefilter keeps it), and the column shift gives the turn to one
    sector. The other is the opposite corner of this near-symmetric world, a look-alike: a descriptor
    only ranks what to search; the match and the vote decide."""
    from slam.place_recognition import PlaceIndex

    occ, origin = make_world()
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    truth = loop_path(1.0 + np.arange(124) * SPACING_M / 0.4, 0.4)

    def cloud(pose: np.ndarray) -> np.ndarray:
        r = raycast(occ, origin, pose, angles, 12.0)
        ok = np.isfinite(r)
        return np.column_stack([r[ok] * np.cos(angles[ok]), r[ok] * np.sin(angles[ok])])

    index = PlaceIndex(20, 60, 12.0)
    for k in range(0, len(truth), 2):
        index.add(k, index.describe(cloud(truth[k])))
    target = 40
    query_pose = se2.compose(truth[target], np.array([0.2, -0.2, np.deg2rad(70.0)]))
    best = index.query(index.describe(cloud(query_pose)), np.ones(len(index), bool), 10, 3)
    right = [b for b in best[:2] if np.hypot(*(truth[b[0], :2] - query_pose[:2])) <= 0.6]
    assert right, best
    k, dist, yaw = right[0]
    assert abs(math.degrees(se2.wrap(yaw - (query_pose[2] - truth[k, 2])))) <= 7.0, best
    assert dist < best[-1][1]
    # not eligible: never returned
    eligible = np.ones(len(index), bool)
    eligible[index.keyframes.index(k)] = False
    assert all(b[0] != k for b in index.query(index.describe(cloud(query_pose)), eligible, 10, 3))


def _place_config(**changes):  # noqa: ANN003, ANN202
    """The wide tier alone with the pool short-lived (3 m: a short pass, like the hospital's 30 s one) and no
    hypothesis-guided searches (which, in a world this small, find the rest of a cluster from one member)."""
    return _wide_config(max_submaps_per_node=0, wide_pool_travel_m=3.0, wide_guided_per_node=0, place_window_m=2.0,
                        place_max_range_m=12.0, **changes)


def test_place_recognition_closes_a_short_return_the_least_recently_tried_wide_search_misses(big_drift):
    """With one wide search per keyframe taken round the candidate submaps least recently tried first, the
    right ones come round too rarely for the short-lived pool to hold three agreeing matches; ranking the
    candidates by their place descriptor sends the searches to the right submaps and the loop closes."""
    truth, local, points = big_drift
    chain_ate = float(np.sqrt(np.mean(np.sum((local[:, :2] - truth[:, :2]) ** 2, axis=1))))
    without = run_global(local, points, loop_closure=_place_config())
    assert without.wide_clusters == 0 and ate(without, truth) > 0.2
    glob = run_global(local, points, loop_closure=_place_config(place_searches_per_node=2))
    assert glob.place_searches > 0 and glob.place_candidates >= 3 and glob.wide_clusters >= 1
    err = ate(glob, truth)
    # measured 0.146 m against the chain's 0.724 m (the normal tier is off here: only the clusters' edges correct)
    assert err <= 0.2 and err < 0.25 * chain_ate, f"ATE {err:.3f} m (chain alone {chain_ate:.3f} m)"


def test_the_vote_counts_submaps_that_share_scans_as_one_piece_of_evidence():
    """Two active submaps hold the same scans (carmen-ring-004-x1: ten members on submaps 0 and 1 voted a
    9.5 m false correction): a cluster on two submaps that share keyframes is not trusted, one on two
    submaps with no keyframe in common is; without spans (the old rule) any two submaps count."""
    from slam.loop_cluster import WideCandidate, accepted, independent_submaps

    info = np.diag([400.0, 400.0, 1000.0])
    right = np.array([2.0, -3.0, np.deg2rad(10.0)])
    spans = {0: (0, 39), 1: (20, 59), 2: (40, 79)}  # local SLAM's two active submaps: s and s+1 share 20 keyframes
    assert independent_submaps({0, 1}, spans) == 1 and independent_submaps({0, 2}, spans) == 2
    assert independent_submaps({0, 1, 2}, spans) == 2 and independent_submaps({0, 1}, None) == 2
    assert independent_submaps({1, 2}, {1: (20, 59), 2: (59, 99)}) == 1  # one shared keyframe is shared scans

    def pool_on(submaps: list[int]) -> list[WideCandidate]:
        return [WideCandidate(500 + k, s, np.zeros(3), info, right, 300.0 + k, 10.0 * s, 0.5)
                for k, s in enumerate(submaps)]

    headings = np.zeros(4)
    shared = pool_on([0, 1, 0, 1])
    assert not accepted(shared, [0, 1, 2, 3], 3, 1.0, headings, 400.0, spans)
    assert accepted(shared, [0, 1, 2, 3], 3, 1.0, headings, 400.0)  # the old rule trusted it
    disjoint = pool_on([0, 2, 0, 2])
    assert accepted(disjoint, [0, 1, 2, 3], 3, 1.0, headings, 400.0, spans)
    # a place-recognised match (its descriptor agreed too) is evidence of its own: the hospital's last
    # return closes on submaps 12 and 13 with such matches only
    placed = [c._replace(place=True) for c in shared]
    assert accepted(placed, [0, 1, 2, 3], 3, 1.0, headings, 400.0, spans)
    assert not accepted([c._replace(place=c.s == 0) for c in pool_on([0, 0, 0, 0])], [0, 1, 2, 3], 3, 1.0, headings,
                        400.0, spans)  # one submap is one submap
