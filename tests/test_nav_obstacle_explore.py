"""In the sim: a box that appears in the path (stop before touching, replan, reach the goal); exploring an unknown world."""

import math

import numpy as np

from spider.runtime.vocabulary import Explore, Goal
from spider_eval.harness import NavHarness
from spider_sim.worlds.floorplan import generated_world
from spider_sim.worlds.world import MovableBox, World, load_world

BOX = MovableBox(0.2, 0.2, 0.5)


def box_distance(feet_xy, box_xy, half=0.2):
    """Distance [m] from points (N, 2) to an axis-aligned box (0 inside)."""
    d = np.maximum(np.abs(feet_xy - box_xy) - half, 0.0)
    return float(np.hypot(d[:, 0], d[:, 1]).min())


def test_a_box_appearing_in_the_path_stops_the_robot_before_contact_then_it_goes_round():
    room = load_world("room")
    world = World(name="room_box", yaml_path=room.yaml_path, grid=room.grid, spawn=(1.0, 4.0, 0.0), movable=(BOX,))
    h = NavHarness(world, seed=0, static_map=True)
    goal = (4.4, 4.0)  # east through the open middle of the room (table north, plant pot south)
    placed = {}

    def drop_box(hh):
        x, y, yaw = hh.robot.true_pose()
        bx, by = x + 0.7 * math.cos(yaw), y + 0.7 * math.sin(yaw)
        hh.robot.place_box(0, bx, by)
        placed["xy"] = np.array([bx, by])
        placed["t"] = hh.record.t[-1]

    h.at(0.5, lambda hh: hh.nav.handle(Goal(*goal)))
    h.at(6.0, drop_box)
    closest = [math.inf]

    def watch(hh):
        if "xy" in placed:
            feet = hh.robot.foot_sites()[:, :2]
            closest[0] = min(closest[0], box_distance(feet, placed["xy"]) - hh.robot.description.foot_radius_m)
        return hh.record.t[-1] > 1.0 and not hh.nav.active

    h.run(90.0, until=watch)
    m = h.metrics()
    h.close()
    assert m["goals"][-1]["status"] == "succeeded", m["goals"]
    assert m["collisions"] == 0, m["collision_pairs"]
    assert closest[0] > 0.02, closest[0]  # never touched the box
    c = m["nav"]["counters"]
    assert c["stops_for_obstacles"] >= 1 and c["replans"] >= 1
    truth = np.asarray(h.record.truth)
    after = np.asarray(h.record.t) > placed["t"]
    assert np.abs(truth[after, 1] - 4.0).max() > 0.4  # went round it
    assert math.hypot(*(truth[-1, :2] - goal)) < 0.2


def test_explores_a_small_unknown_world_to_95_percent_ends_by_itself_and_returns():
    world = generated_world("small_office", width_m=8.0, height_m=6.0, rooms_x=2, seed=3, furniture=0)
    h = NavHarness(world, seed=0, static_map=False)
    h.at(0.5, lambda hh: hh.nav.handle(Explore()))
    h.run(400.0, until=lambda hh: hh.record.t[-1] > 1.0 and not hh.nav.active)
    h.fresh_map()
    m = h.metrics()
    h.close()
    assert not h.nav.active, "exploration did not end by itself"
    assert h.coverage() >= 0.95, h.coverage()
    assert m["collisions"] == 0, m["collision_pairs"]
    ret = m["goals"][-1]
    assert ret["kind"] == "return" and ret["status"] == "succeeded"
    assert math.hypot(*(np.asarray(h.record.truth)[-1, :2] - np.asarray(world.spawn[:2]))) < 0.25
    ex = m["nav"]["exploration"]  # metrics.json says why it ended: the explorer found nothing worth visiting, then it walked home
    assert ex["ended"] == "no_frontier" and ex["state"] == "home", ex
    assert "no frontier worth visiting" in ex["reason"] and ex["t_done"] <= ret["t_start"] + 1e-6
