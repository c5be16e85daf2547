"""The navigator beside the loop: planning and costmap updates on its own thread, the controller every tick."""

import math

import numpy as np

from spider.runtime.vocabulary import Goal
from spider_eval.harness import NavHarness
from spider_sim.worlds.world import World, load_world


def test_threaded_navigator_plans_beside_the_loop_and_reaches_the_goal():
    room = load_world("room")
    world = World(name="room_mid", yaml_path=room.yaml_path, grid=room.grid, spawn=(1.0, 4.0, 0.0))
    h = NavHarness(world, seed=2, static_map=True, threaded=True)
    h.at(0.5, lambda hh: hh.nav.handle(Goal(4.4, 4.0, math.pi / 2)))
    h.run(60.0, until=lambda hh: hh.record.t[-1] > 1.0 and not hh.nav.active)
    m = h.metrics()
    h.close()
    c = m["nav"]["counters"]
    assert m["goals"][-1]["status"] == "succeeded", m["goals"]
    assert c["plans"] >= 1 and c["plans_in_loop_thread"] == 0  # every plan ran on the navigator's thread
    truth = np.asarray(h.record.truth)[-1]
    assert math.hypot(truth[0] - 4.4, truth[1] - 4.0) < 0.2
    assert abs((truth[2] - math.pi / 2 + math.pi) % (2 * math.pi) - math.pi) < 0.25
    assert m["collisions"] == 0
    assert not h.nav._thread.is_alive()  # close() stopped the worker
