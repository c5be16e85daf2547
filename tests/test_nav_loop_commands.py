"""Loop commands sent during a goto take effect: the navigation harness is `spider run`'s own loop.

The harness this replaced threw the stack's loop commands away (mapping on/off, lidar mode, set
pose); on the one loop a panel's "stop mapping" and a lidar mode reach SLAM and the sim's lidar
while the navigator walks to its goal, as they do in `spider run` and the station.
"""

import math

import numpy as np

from spider.runtime.loop import ControlLoop
from spider.runtime.vocabulary import Goal, LidarMode, SetMapping
from spider_eval.harness import NavHarness
from tests.test_command_stack import Events as Panel  # a person source that only sends loop commands at given times


def test_mapping_off_and_a_lidar_mode_during_a_goto_take_effect():
    sector = (-math.pi / 2, math.pi / 2)
    panel = Panel([(4.0, SetMapping(False)), (4.0, LidarMode(8.0, sector)), (12.0, SetMapping(True))])
    h = NavHarness("room", seed=0, static_map=True, persons=[panel])
    assert isinstance(h.loop, ControlLoop) and h.loop is h.session.loop  # the session's loop, not a copy
    h.at(0.5, lambda hh: hh.nav.handle(Goal(3.0, 4.5)))
    mapped_at: dict[float, int] = {}  # scans SLAM has processed by each run time
    for t in (4.0, 8.0, 12.0):
        h.run(t - (h.record.t[-1] if h.record.t else 0.0))
        mapped_at[t] = len(h.slam.results)
    assert h.nav.active  # still walking to the goal when mapping went off and came back
    h.run(60.0, until=lambda hh: not hh.nav.active and hh.record.t[-1] > 13.0)
    m = h.metrics()
    mode = h.robot.lidar_mode()
    scans = h.loop.record.scan_stamps
    h.close()
    # mapping off from 4 s to 12 s: scans kept arriving, none reached SLAM; on again after 12 s
    assert mapped_at[8.0] <= mapped_at[4.0] + 1, mapped_at
    assert len(h.slam.results) > mapped_at[12.0], "mapping did not come back on"
    assert sum(4.1 < s < 11.9 for s in scans) >= 30  # the lidar ran on (8 Hz)
    # the lidar mode reached the sim's lidar: 8 Hz, the front half only
    assert mode.rate_hz == 8.0 and mode.sector == sector
    assert m["goals_reached"] == 1 and m["collisions"] == 0, m
    assert not h.loop.record.ignored  # nothing the loop could not act on
