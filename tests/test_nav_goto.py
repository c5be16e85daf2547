"""Goto in the sim (SimRobot + gait + SLAM + command stack + navigator): across the office and back, bad goals, a person's Stop."""

import math

import numpy as np
import pytest

from gait.commands import Stop
from spider.runtime.vocabulary import Goal
from nav.costmap import Costmap
from nav.planner import PlannerConfig, plan
from spider_eval.harness import NavHarness
from spider_sim.worlds.world import World, load_world


def shortest_m(harness, a, b):
    """Shortest path for the robot's centre on the true floor plan (footprint radius kept, no cost term)."""
    cm = Costmap(harness.nav.cfg.costmap)
    g = harness.world.grid
    cm.update_map(g.data, g.resolution, g.origin)
    p = plan(cm, a, b, PlannerConfig(cost_weight=0.0))
    assert p.ok, p.reason
    return p.length_m


def done(h):
    return h.record.t[-1] > 1.0 and not h.nav.active


def test_goto_across_the_office_and_back():
    h = NavHarness("office", seed=0, static_map=True)
    far, home = (14.5, 7.5), tuple(h.spawn[:2])
    h.at(0.5, lambda hh: hh.nav.handle(Goal(*far)))
    h.run(160.0, until=done)
    n_out = len(h.record.truth)
    h.nav.handle(Goal(home[0], home[1], 0.0))
    h.run(160.0, until=done)
    m = h.metrics()
    h.close()
    goals = m["goals"]
    assert [g["status"] for g in goals] == ["succeeded", "succeeded"], goals
    truth = np.asarray(h.record.truth)
    assert math.hypot(*(truth[n_out - 1, :2] - far)) < 0.2
    assert math.hypot(*(truth[-1, :2] - home)) < 0.2 and abs(truth[-1, 2]) < 0.25
    assert m["collisions"] == 0, m["collision_pairs"]
    assert m["min_clearance_m"] > 0.0
    walked_out = float(np.hypot(*np.diff(truth[:n_out, :2], axis=0).T).sum())
    walked_back = float(np.hypot(*np.diff(truth[n_out - 1:, :2], axis=0).T).sum())
    best = shortest_m(h, home, far)
    assert walked_out < 1.25 * best and walked_back < 1.25 * best, (walked_out, walked_back, best)


def closed_room_office() -> World:
    """The office with the door of the north-east room walled up: that room is free but unreachable."""
    w = load_world("office")
    g = w.grid
    data = g.data.copy()
    rc0, rc1 = g.world_to_cell(np.array([13.3, 5.55])), g.world_to_cell(np.array([14.4, 5.95]))
    data[rc0[0]:rc1[0] + 1, rc0[1]:rc1[1] + 1] = 100
    from slam.map_io import GridMap

    return World(name="office_closed", yaml_path=w.yaml_path, grid=GridMap(data, g.resolution, g.origin), spawn=w.spawn)


def test_bad_goals_fail_with_a_reason_and_the_robot_stays():
    h = NavHarness(closed_room_office(), seed=0, static_map=True)
    h.run(0.5)
    p0 = np.asarray(h.robot.true_pose())
    reasons = []
    for goal in (Goal(4.0, 7.0), Goal(50.0, 50.0), Goal(14.5, 7.5)):  # inside a wall, outside the map, behind a closed wall
        h.nav.handle(goal)
        h.run(3.0, until=done)
        assert not h.nav.active
        reasons.append(h.nav.goals[-1]["reason"])
        assert h.nav.goals[-1]["status"] == "failed"
    h.run(1.0)
    h.close()
    assert reasons[0].startswith("goal_in_obstacle") and "nearest reachable point" in reasons[0]
    assert reasons[1].startswith("outside_map")
    assert reasons[2].startswith("unreachable") and "nearest reachable point" in reasons[2]
    moved = float(np.hypot(*(np.asarray(h.robot.true_pose())[:2] - p0[:2])))
    assert moved < 0.03
    assert set(h.record.sources) <= {"navigator", "none"}


class PanelStop:
    """A person's Stop button pressed at ``t_s`` (what the station panel sends): no opinion before."""

    name = "panel"
    done = False

    def __init__(self, t_s: float) -> None:
        self.t_s = t_s

    def command(self, t):
        return Stop() if t >= self.t_s else None


def test_a_persons_stop_during_a_goto_stops_the_robot_within_one_gait_cycle():
    t_stop = 8.0
    h = NavHarness("room", seed=1, static_map=True, persons=[PanelStop(t_stop)])
    h.at(0.5, lambda hh: hh.nav.handle(Goal(8.0, 4.5)))
    h.run(t_stop + 4.0)
    h.close()
    t = np.asarray(h.record.t)
    xy = np.asarray(h.record.truth)[:, :2]
    speed = np.hypot(*np.gradient(xy, t, axis=0).T)
    cycle_s = h.gait.params.cycle(h.gait.params.pattern)[0]
    before = (t > t_stop - 2.0) & (t < t_stop)
    assert speed[before].mean() > 0.15  # it was walking
    after = t > t_stop + cycle_s
    window = np.convolve(speed, np.ones(10) / 10, mode="same")  # 0.2 s mean (the body sways within a step)
    assert window[after].max() < 0.02, window[after].max()
    assert not h.nav.active and h.nav.goals[-1]["status"] == "canceled"
    assert h.record.sources[-1] == "panel"
