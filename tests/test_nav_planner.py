"""Planner: A* is optimal (against scipy's Dijkstra on the same graph), smoothed paths stay clear, bad goals get reasons."""

import time

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from nav.costmap import Costmap, CostmapConfig
from nav.planner import PlannerConfig, distance_field, plan, step_multipliers, _search

RES = 0.05


def random_map(rng, h=40, w=50, walls=12):
    d = np.zeros((h, w), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    for _ in range(walls):
        r, c, n = rng.integers(1, h - 1), rng.integers(1, w - 1), rng.integers(3, 15)
        if rng.random() < 0.5:
            d[r, c:c + n] = 100
        else:
            d[r:r + n, c] = 100
    return d


def dijkstra_reference(mult):
    """The same graph for scipy: 8-connected, step = length * multiplier of the cell entered, no corner cutting."""
    h, w = mult.shape
    src, dst, wt = [], [], []
    for r in range(h):
        for c in range(w):
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if (dr or dc) and 0 <= rr < h and 0 <= cc < w and mult[rr, cc] >= 0:
                        if dr and dc and (mult[r, cc] < 0 or mult[rr, c] < 0):
                            continue
                        src.append(r * w + c), dst.append(rr * w + cc), wt.append(mult[rr, cc] * (np.sqrt(2) if dr and dc else 1.0))
    return coo_matrix((wt, (src, dst)), shape=(h * w, h * w)).tocsr()


@pytest.mark.parametrize("seed", range(4))
def test_astar_cost_equals_dijkstra_on_small_grids(seed):
    rng = np.random.default_rng(seed)
    cm = Costmap(CostmapConfig(robot_radius_m=0.06, inflation_radius_m=0.3))
    cm.update_map(random_map(rng), RES, (0.0, 0.0))
    mult = step_multipliers(cm.cost, False, 3.0, 1.5)
    graph = dijkstra_reference(mult)
    free = np.argwhere(mult > 0)
    h, w = mult.shape
    for _ in range(6):
        a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
        ref = dijkstra(graph, indices=a[0] * w + a[1])[b[0] * w + b[1]]
        g, parent, found, _ = _search(mult, int(a[0]), int(a[1]), int(b[0]), int(b[1]), True)
        assert found == np.isfinite(ref)
        if found:
            assert g[b[0] * w + b[1]] == pytest.approx(ref, rel=2e-6)  # A* tie-breaking: within (1 + 1e-6)
        # Dijkstra mode of the same kernel agrees everywhere
        gd, _, _, _ = _search(mult, int(a[0]), int(a[1]), -1, -1, False)
        full = dijkstra(graph, indices=a[0] * w + a[1])
        np.testing.assert_allclose(gd, full, rtol=1e-9)


def corridor_map():
    d = np.zeros((60, 120), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    d[:, 60] = 100
    d[25:35, 60] = 0  # a 0.5 m door
    return d


def test_path_is_smooth_short_and_clear_of_the_inscribed_zone():
    cfg = CostmapConfig(robot_radius_m=0.15, inflation_radius_m=0.4)
    cm = Costmap(cfg)
    cm.update_map(corridor_map(), RES, (0.0, 0.0))
    p = plan(cm, (0.5, 0.5), (5.5, 2.5))
    assert p.ok, p.reason
    assert np.allclose(p.path[0], (0.5, 0.5)) and np.allclose(p.path[-1], (5.5, 2.5))
    assert np.all(cm.cost_at(p.path) < 253)
    straight = np.hypot(5.5 - 3.0, 2.5 - 1.5) + np.hypot(3.0 - 0.5, 1.5 - 0.5)  # through the door's middle
    assert p.length_m < 1.1 * straight
    steps = np.hypot(*np.diff(p.path, axis=0).T)
    assert steps.max() <= 0.05 + 1e-9
    assert len(p.clearance_m) == len(p.path) and p.clearance_m.min() > 0.15


def test_bad_goals_are_rejected_with_a_reason_and_the_nearest_reachable_point():
    cm = Costmap(CostmapConfig(robot_radius_m=0.15, inflation_radius_m=0.4))
    d = corridor_map()
    d[25:35, 60] = 100  # close the door
    cm.update_map(d, RES, (0.0, 0.0))
    out = plan(cm, (0.5, 0.5), (20.0, 1.0))
    assert not out.ok and out.reason == "outside_map" and out.nearest is not None
    inwall = plan(cm, (0.5, 0.5), (3.02, 1.5))
    assert not inwall.ok and inwall.reason == "goal_in_obstacle"
    assert np.hypot(*(inwall.nearest - (3.02, 1.5))) < 0.3
    behind = plan(cm, (0.5, 0.5), (4.5, 1.5))
    assert not behind.ok and behind.reason == "unreachable"
    assert behind.nearest[0] < 3.0  # the nearest reachable point is on this side of the wall
    tol = plan(cm, (0.5, 0.5), (3.02, 1.5), PlannerConfig(tolerance_m=0.5))  # NavFn's tolerance: plan to the nearest
    assert tol.ok and np.allclose(tol.path[-1], tol.nearest)
    assert plan(cm, (-5.0, 0.5), (1.0, 1.0)).reason == "start_outside_map"


def test_unknown_is_a_wall_for_goals_and_passable_for_exploration():
    d = corridor_map()
    d[:, 40:50] = -1
    cm = Costmap(CostmapConfig(robot_radius_m=0.15, inflation_radius_m=0.4))
    cm.update_map(d, RES, (0.0, 0.0))
    assert plan(cm, (0.5, 1.5), (2.8, 1.5)).reason == "unreachable"
    assert plan(cm, (0.5, 1.5), (2.8, 1.5), PlannerConfig(allow_unknown=True)).ok
    f = distance_field(cm, (0.5, 1.5))
    assert np.isinf(f[30, 55]) and np.isfinite(f[30, 10])


def test_plans_on_a_40_m_map_at_5_cm_within_generous_time():
    rng = np.random.default_rng(1)
    d = np.zeros((800, 800), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    for k in range(1, 8):  # offices: walls every 5 m with doors
        d[k * 100, :] = 100
        d[:, k * 100] = 100
        for j in range(8):
            d[k * 100, j * 100 + 40:j * 100 + 60] = 0
            d[j * 100 + 40:j * 100 + 60, k * 100] = 0
    cm = Costmap()
    cm.update_map(d, RES, (0.0, 0.0))
    plan(cm, (1.0, 1.0), (2.0, 2.0))  # compiled
    t0 = time.perf_counter()
    p = plan(cm, (1.0, 1.0), (38.7, 38.2))
    dt = time.perf_counter() - t0
    assert p.ok and p.length_m > 37 * np.sqrt(2)
    assert dt < 1.0  # the benchmark's goal is 0.1 s on an idle machine (scripts/bench_nav.py)
    # the big map was searched 2x coarser (max pooled): the path is still clear on the full costmap and as short
    assert np.all(cm.cost_at(p.path) < 253)
    full = plan(cm, (1.0, 1.0), (38.7, 38.2), PlannerConfig(downsampling_factor=1))
    assert full.ok and p.expanded < 0.5 * full.expanded
    assert p.length_m < 1.03 * full.length_m
    _ = rng
