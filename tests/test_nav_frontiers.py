"""Frontiers and the explorer: frontier cells, sizes, both selection rules, blacklist, done when nothing is left."""

import numpy as np
import pytest

from nav.costmap import Costmap, CostmapConfig
from nav.explorer import Explorer, ExplorerConfig
from nav.frontiers import explore_lite_cost, find_frontiers, frontier_mask

RES = 0.05


def two_room_map():
    """A known west room (x 0..3 m) with the east part unknown behind a 1 m opening, and a small unknown pocket."""
    d = np.full((60, 140), -1, np.int8)
    d[:, :60] = 0
    d[0, :60] = d[-1, :60] = d[:, 0] = 100
    d[:, 60] = 100
    d[20:40, 60] = 0  # the opening: free cells next to the unknown east part
    d[5:8, 30:33] = -1  # a tiny unknown pocket (9 cells): too small to count
    return d


def test_frontier_cells_and_size():
    d = two_room_map()
    mask = frontier_mask(d)
    assert mask[25, 61] and not mask[25, 70] and not mask[25, 59]
    fr = find_frontiers(d, RES, (0.0, 0.0), (1.0, 1.5), min_size_m=0.5)
    assert len(fr) == 1
    f = fr[0]
    assert f.size_m == pytest.approx(20 * RES)  # the opening: unknown cells with a free 4-neighbour
    np.testing.assert_allclose(f.centroid, (3.075, 1.5), atol=0.06)
    assert f.gain_m2 > 5.0
    assert explore_lite_cost(f) == pytest.approx(3.0 * f.min_distance_m - f.size_m)
    small = find_frontiers(d, RES, (0.0, 0.0), (1.0, 1.5), min_size_m=0.1)
    assert len(small) == 2


@pytest.mark.parametrize("rule", ["gain", "explore_lite"])
def test_explorer_picks_the_reachable_frontier_blacklists_and_finishes(rule):
    d = two_room_map()
    cm = Costmap(CostmapConfig(robot_radius_m=0.2, inflation_radius_m=0.4))
    cm.update_map(d, RES, (0.0, 0.0))
    ex = Explorer(ExplorerConfig(rule=rule))
    c = ex.choose(d, cm, np.array([1.0, 1.5]), t=0.0)
    assert c is not None and abs(c.goal[0] - 3.0) < 0.7 and abs(c.goal[1] - 1.5) < 0.6
    ex.add_blacklist(c.goal)
    assert ex.choose(d, cm, np.array([1.0, 1.5]), t=1.0) is None  # nothing else worth visiting
    d2 = d.copy()
    d2[:, 60:] = 0
    d2[:, -1] = d2[0, :] = d2[-1, :] = 100
    ex2 = Explorer(ExplorerConfig(rule=rule))
    assert ex2.choose(d2, cm, np.array([1.0, 1.5]), t=0.0) is None  # fully known: done


def test_gain_rule_skips_unreachable_frontiers_and_prefers_gain_per_path_metre():
    d = two_room_map()
    d[20:40, 60] = 100  # close the opening: that frontier is now unreachable
    d[1:59, 1:3] = 0
    d[:, 10] = 100
    d[40:50, 10] = 0  # a door to a west strip
    d[45, 1] = -1
    cm = Costmap(CostmapConfig(robot_radius_m=0.1, inflation_radius_m=0.3))
    cm.update_map(d, RES, (0.0, 0.0))
    ex = Explorer(ExplorerConfig(rule="gain", min_frontier_size_m=0.0))
    c = ex.choose(d, cm, np.array([1.5, 1.5]), t=0.0)
    assert c is None or c.goal[0] < 3.0  # never the walled-off east side


def test_progress_timeout_and_rule_names():
    ex = Explorer(ExplorerConfig(progress_timeout_s=5.0))
    d = two_room_map()
    cm = Costmap(CostmapConfig(robot_radius_m=0.2, inflation_radius_m=0.4))
    cm.update_map(d, RES, (0.0, 0.0))
    ex.choose(d, cm, np.array([1.0, 1.5]), t=0.0)
    ex.choose(d, cm, np.array([1.0, 1.5]), t=4.0)
    assert not ex.timed_out(4.0)
    assert ex.timed_out(6.0)
    with pytest.raises(ValueError, match="explore_lite"):
        ExplorerConfig(rule="random")


def test_the_blind_disk_under_the_robot_is_no_frontier():
    """The lidar does not see the floor under the robot: that unknown disk moves with it and must not be a goal."""
    d = np.zeros((60, 60), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    yy, xx = np.mgrid[:60, :60]
    d[(yy - 30) ** 2 + (xx - 30) ** 2 <= 36] = -1  # 0.3 m blind disk around the robot at (1.525, 1.525)
    cm = Costmap(CostmapConfig(robot_radius_m=0.2, inflation_radius_m=0.4))
    cm.update_map(d, RES, (0.0, 0.0))
    assert len(find_frontiers(d, RES, (0.0, 0.0), (1.5, 1.5), min_size_m=0.5)) == 1  # the raw map has it
    ex = Explorer(ExplorerConfig(rule="gain"))
    for x in np.linspace(1.2, 1.5, 4):  # the robot walked up to where it stands
        ex.note_pose(np.array([x, 1.5]))
    assert ex.choose(d, cm, np.array([1.5, 1.5]), t=0.0) is None  # footprint cleared: nothing to explore


def test_gain_rule_counts_seldom_seen_cells_as_unexplored():
    """Cells between 25 and 50 % (free enough to drive on, not yet on the map as free) are frontier material
    for our rule, not for explore_lite (which sees the costmap's free/unknown only)."""
    d = two_room_map()
    d[20:40, 60] = 100  # closed: no unknown frontier left
    d[10:50, 35:59] = 40  # a patch seen only once
    cm = Costmap(CostmapConfig(robot_radius_m=0.2, inflation_radius_m=0.4))
    cm.update_map(d, RES, (0.0, 0.0))
    c = Explorer(ExplorerConfig(rule="gain")).choose(d, cm, np.array([1.0, 1.5]), t=0.0)
    assert c is not None and 1.4 < c.goal[0] < 1.9  # the patch's near edge (x = 1.75 m)
    assert Explorer(ExplorerConfig(rule="explore_lite")).choose(d, cm, np.array([1.0, 1.5]), t=0.0) is None


def test_unknown_slivers_between_far_beams_are_no_frontier_but_the_opening_stays():
    from nav.frontiers import fill_beam_gaps

    d = two_room_map()
    d[30, 5:55] = -1  # a 1-cell unknown sliver across the known room (beams further apart than a cell)
    d[10:12, 20:50] = -1  # and a 2-cell one
    assert len(find_frontiers(d, RES, (0.0, 0.0), (1.0, 1.5), min_size_m=0.5)) == 3
    f = fill_beam_gaps(d, 2)
    assert (f[30, 5:55] == 0).all() and (f[10:12, 20:50] == 0).all()
    fr = find_frontiers(f, RES, (0.0, 0.0), (1.0, 1.5), min_size_m=0.5)
    assert len(fr) == 1 and fr[0].size_m == pytest.approx(20 * RES)  # the opening to the east is still there


def test_gain_rule_blacklists_the_whole_frontier_not_only_its_goal():
    """A long frontier has goals a metre apart: once given up, none of them is tried again (explore_lite's
    blacklist is the goal point only)."""
    d = two_room_map()
    d[5:55, 60] = 0  # a 2.5 m wide opening: one long frontier
    cm = Costmap(CostmapConfig(robot_radius_m=0.2, inflation_radius_m=0.4))
    cm.update_map(d, RES, (0.0, 0.0))
    ex = Explorer(ExplorerConfig(rule="gain", blacklist_radius_m=0.3))
    c = ex.choose(d, cm, np.array([1.0, 1.5]), t=0.0)
    ex.add_blacklist(c.goal)
    assert ex.choose(d, cm, np.array([1.0, 0.5]), t=1.0) is None
    lite = Explorer(ExplorerConfig(rule="explore_lite", blacklist_radius_m=0.3))
    c = lite.choose(d, cm, np.array([1.0, 1.5]), t=0.0)
    lite.add_blacklist(c.goal)
    c2 = lite.choose(d, cm, np.array([1.0, 0.5]), t=1.0)
    assert c2 is None or np.hypot(*(c2.goal - c.goal)) > 0.3



def test_explore_lite_cost_is_m_explores_frontier_cost_resolution_factor_included():
    """m-explore's frontierCost: potential_scale * min_distance[m] * resolution - gain_scale * size[cells] * resolution."""
    d = two_room_map()
    f = find_frontiers(d, RES, (0.0, 0.0), (1.0, 1.5), min_size_m=0.5)[0]
    cells = f.size_m / RES
    assert explore_lite_cost(f, 3.0, 1.0, RES) == pytest.approx(3.0 * f.min_distance_m * RES - 1.0 * cells * RES)


def test_explore_lite_finds_only_frontiers_on_the_robots_free_space():
    """frontier_search.cpp's searchFrom: a breadth-first search over free cells from the robot."""
    from nav.frontiers import explore_lite_frontiers

    d = two_room_map()
    assert len(explore_lite_frontiers(d, RES, (0.0, 0.0), (1.0, 1.5))) == 1
    d[:, 30] = 100  # a wall between the robot and the opening
    assert explore_lite_frontiers(d, RES, (0.0, 0.0), (1.0, 1.5)) == []
    assert len(find_frontiers(d, RES, (0.0, 0.0), (1.0, 1.5))) == 1  # the map still has it


def test_visible_unknown_area_is_blocked_by_walls():
    from nav.frontiers import visible_unknown_m2

    d = two_room_map()
    unknown, wall = d < 0, d >= 65
    at_door = visible_unknown_m2(unknown, wall, (30, 58), RES, 4.0)
    assert at_door > 8.0  # the east part through the 1 m opening
    far = visible_unknown_m2(unknown, wall, (30, 20), RES, 4.0)
    assert far < at_door / 2
    d2 = d.copy()
    d2[20:40, 60] = 100  # close the opening: nothing unknown in sight but the pocket
    assert visible_unknown_m2(d2 < 0, d2 >= 65, (30, 58), RES, 4.0) < 0.05


def test_explore_lite_sends_the_centroid_and_blacklists_it_after_the_progress_timeout():
    d = two_room_map()
    cm = Costmap(CostmapConfig(robot_radius_m=0.2, inflation_radius_m=0.4))
    cm.update_map(d, RES, (0.0, 0.0))
    ex = Explorer(ExplorerConfig(rule="explore_lite", progress_timeout_s=30.0))
    c = ex.choose(d, cm, np.array([1.0, 1.5]), t=0.0)
    np.testing.assert_allclose(c.goal, c.frontier.centroid)  # the centroid itself, as explore_lite sends it
    assert ex.due(1.0, new_map=False) and not ex.due(0.5, new_map=True)  # planner_frequency 1 Hz, maps or not
    assert ex.choose(d, cm, np.array([1.0, 1.5]), t=20.0) is not None  # no progress yet, within the timeout
    assert ex.choose(d, cm, np.array([1.0, 1.5]), t=31.0) is None  # no progress for 30 s: blacklisted, none left
    assert ex.given_up and "no progress" in ex.given_up[0][1]


def test_gain_rule_stops_when_what_is_left_would_show_too_little():
    """The coverage-aware stop rule: a frontier long enough for explore_lite, behind which almost nothing is unknown."""
    d = np.zeros((60, 100), np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    d[20:22, 60:80] = -1  # a 1 m sliver of unknown (a table's shadow, 2 cells deep) with walls on both sides
    d[19, 60:80] = d[22, 60:80] = 100
    cm = Costmap(CostmapConfig(robot_radius_m=0.2, inflation_radius_m=0.4))
    cm.update_map(d, RES, (0.0, 0.0))
    assert find_frontiers(d, RES, (0.0, 0.0), (1.0, 1.5), min_size_m=0.05, known_free_thresh=25)  # it is a frontier
    ex = Explorer(ExplorerConfig(rule="gain", min_frontier_size_m=0.05, min_gain_m2=0.2, beam_gap_cells=0))
    assert ex.choose(d, cm, np.array([1.0, 1.5]), t=0.0) is None
    assert "would show" in ex.done_reason and ex.counts["small_gain"] >= 1
