"""Costmap: lethal cells, Nav2's inflation fall-off, unknown as a choice, incremental updates equal a rebuild."""

import numpy as np
import pytest

from nav.costmap import INSCRIBED, LETHAL, MAX_INFLATED, UNKNOWN, Costmap, CostmapConfig, inflate, classify

RES = 0.05


def room(h=80, w=100):
    d = np.zeros((h, w), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    return d


def test_inflation_follows_nav2_formula_and_marks_lethal_and_inscribed():
    cfg = CostmapConfig(robot_radius_m=0.3, inflation_radius_m=0.8, cost_scaling_factor=5.0)
    d = room()
    d[40, 50] = 100  # a post
    cm = Costmap(cfg)
    cm.update_map(d, RES, (0.0, 0.0))
    assert cm.cost[40, 50] == LETHAL
    # along the row from the post: distance from its edge = (k - 0.5) cells
    for k in range(1, 20):
        dist = (k - 0.5) * RES
        want = INSCRIBED if dist <= 0.3 else (int(MAX_INFLATED * np.exp(-5.0 * (dist - 0.3))) if dist <= 0.8 else 0)
        assert abs(int(cm.cost[40, 50 + k]) - want) <= 1, (k, cm.cost[40, 50 + k], want)
    # cost falls off monotonically away from the obstacle
    row = cm.cost[40, 51:70].astype(int)
    assert np.all(np.diff(row) <= 0)


def test_unknown_is_kept_as_unknown_and_thresholds_classify():
    d = room()
    d[10:20, 10:20] = -1
    d[30, 30] = 55  # between free (< 50) and occupied (>= 65): unknown
    lethal, unknown = classify(d, CostmapConfig())
    assert unknown[15, 15] and unknown[30, 30] and not lethal[30, 30]
    cm = Costmap()
    cm.update_map(d, RES, (0.0, 0.0))
    assert np.all(cm.cost[10:20, 10:20] == UNKNOWN)


def test_incremental_update_equals_full_rebuild_and_touches_few_cells():
    d = room(400, 400)
    cm = Costmap()
    assert cm.update_map(d, RES, (1.0, 2.0)) == "full"
    d2 = d.copy()
    d2[200:205, 100:110] = 100  # a new obstacle
    d2[300, 300] = -1
    assert cm.update_map(d2, RES, (1.0, 2.0)) == "incremental"
    ref = Costmap()
    ref.update_map(d2, RES, (1.0, 2.0))
    np.testing.assert_array_equal(cm.cost, ref.cost)
    assert cm.updates["cells"] - 400 * 400 < 0.5 * 400 * 400
    assert cm.update_map(d2, RES, (1.0, 2.0)) == "unchanged"


def test_grown_aligned_map_is_reembedded_and_matches_rebuild():
    d = room(100, 100)
    cm = Costmap()
    cm.update_map(d, RES, (0.0, 0.0))
    big = np.full((140, 160), -1, np.int8)
    big[20:120, 30:130] = d  # the same map, grown by 30 cells west and 20 south
    big[50, 60] = 100
    assert cm.update_map(big, RES, (-30 * RES, -20 * RES)) == "incremental"
    ref = Costmap()
    ref.update_map(big, RES, (-30 * RES, -20 * RES))
    np.testing.assert_array_equal(cm.cost, ref.cost)


def test_obstacle_layer_adds_and_clears():
    d = room()
    cm = Costmap()
    cm.update_map(d, RES, (0.0, 0.0))
    before = cm.cost.copy()
    mark = np.zeros_like(cm.obstacle)
    mark[40, 50] = True
    cm.set_obstacles(mark)
    assert cm.cost[40, 50] == LETHAL and cm.cost[40, 55] == INSCRIBED
    cm.set_obstacles(np.zeros_like(mark))
    np.testing.assert_array_equal(cm.cost, before)


def test_world_cell_round_trip_and_bad_config():
    cm = Costmap()
    cm.update_map(room(), RES, (-1.0, 3.0))
    rc = cm.world_to_cell(np.array([[-1.0 + 0.26, 3.0 + 0.11]]))
    assert rc.tolist() == [[2, 5]]
    np.testing.assert_allclose(cm.cell_to_world(rc), [[-1.0 + 0.275, 3.0 + 0.125]])
    with pytest.raises(ValueError):
        CostmapConfig(robot_radius_m=0.5, inflation_radius_m=0.3)
