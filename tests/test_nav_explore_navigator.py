"""The navigator's exploration loop without the sim: a robot whose legs slip (its pose never moves) on a map
with an unknown room behind an opening. A goal it is stuck on is given up and blacklisted (explore_lite's
move_base ABORTED), and the exploration goes on to the next frontier instead of ending there."""

from types import SimpleNamespace

import numpy as np

from spider.runtime.vocabulary import Explore
from slam.map_io import GridMap
from nav.explorer import ExplorerConfig
from spider.navigation.navigator import NavConfig, Navigator

RES = 0.05


def house():
    """A known west room (x 0..3 m, y 0..3 m) with unknown space east of x = 3 m behind two openings."""
    d = np.full((60, 140), -1, np.int8)
    d[:, :60] = 0
    d[0, :60] = d[-1, :60] = d[:, 0] = 100
    d[:, 60] = 100
    d[8:26, 60] = 0  # two 0.9 m openings
    d[36:54, 60] = 0
    return GridMap(d, RES, (0.0, 0.0, 0.0))


def snap(t, pose, grid, seq):
    return SimpleNamespace(t=t, pose=np.asarray(pose, float), latest_scan=None, scan_seq=0, map=grid, map_seq=seq,
                           slam_pose=None, slam_stamp=None)


def test_a_stuck_exploration_goal_is_blacklisted_and_the_exploration_goes_on():
    # the explorer's own progress timeout off: the navigator's recovery behaviours are what give up here
    cfg = NavConfig(stuck_timeout_s=3.0, explorer=ExplorerConfig(progress_timeout_s=1e3, goal_time_per_m_s=None))
    nav = Navigator(cfg, threaded=False)
    grid, pose = house(), (1.0, 1.5, 0.0)
    nav.publish(snap(0.0, pose, grid, 1))
    nav.handle(Explore())
    t, first = 0.0, None
    while t < 120.0 and nav.active:
        t += 0.02
        nav.command(t)
        nav.publish(snap(t, pose, grid, 1 + int(t // 2.0)))  # a new (same) map every 2 s; the robot never moves
        if first is None and nav.goal is not None:
            first = (nav.goal.x, nav.goal.y)
        if any(g["status"] == "failed" for g in nav.goals):
            break
    failed = [g for g in nav.goals if g["status"] == "failed"]
    assert failed and "stuck" in failed[0]["reason"], nav.goals
    assert nav.active and nav.exploring and not nav.returning  # the exploration is not over
    assert nav.counters["blacklisted"] >= 1
    for _ in range(200):  # it picks another frontier
        t += 0.02
        nav.command(t)
        nav.publish(snap(t, pose, grid, 1 + int(t // 2.0)))
    assert nav.goal is not None and np.hypot(nav.goal.x - first[0], nav.goal.y - first[1]) > 0.5
