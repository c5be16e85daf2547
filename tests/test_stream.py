"""The state stream: inline observers see every tick's snapshot in order; a slow subscriber loses
snapshots (counted) and never delays the publisher; the loop's snapshot carries the newest of each kind."""

from __future__ import annotations

import threading
import time

import numpy as np

from gait.engine import GaitEngine
import se2
from slam import SlamConfig, SlamEngine
from spider.runtime.command_file import parse_commands
from spider.runtime.command_source import CommandStack, ScriptSource
from spider.runtime.loop import ControlLoop, LoopConfig
from spider.estimators.slam_runner import InStepSlam
from spider.runtime.stream import Snapshot, StateStream
from spider.runtime.vocabulary import Stop
from tests.test_command_stack import PaperRobot


def _snap(k: int) -> Snapshot:
    z = np.zeros(3)
    return Snapshot(t=0.02 * k, tick=k, command=Stop(), source="test", q=np.zeros((8, 3)), phases=np.zeros(8),
                    powered=True, pose=z, odom=z)


class Ticks:
    name = "ticks"

    def __init__(self) -> None:
        self.seen: list[Snapshot] = []
        self.closed = False

    def publish(self, snap: Snapshot) -> None:
        self.seen.append(snap)

    def close(self) -> None:
        self.closed = True


def test_a_slow_subscriber_drops_the_oldest_and_never_blocks_the_publisher():
    stream = StateStream()
    slow = stream.subscribe(maxlen=3)
    got: list[int] = []

    def reader() -> None:
        while True:
            snap = slow.get(timeout=5.0)
            if snap is None:
                return
            got.append(snap.tick)
            time.sleep(0.05)  # far slower than the publisher

    thread = threading.Thread(target=reader)
    thread.start()
    t0 = time.perf_counter()
    for k in range(200):
        stream.publish(_snap(k))
    publish_s = time.perf_counter() - t0
    time.sleep(0.3)
    stream.close()
    thread.join(10.0)
    assert publish_s < 0.05 * 10  # 200 snapshots in less time than ten of the reader's 50 ms naps
    assert slow.dropped > 150 and slow.delivered + slow.dropped == 200
    assert got == sorted(got) and got[-1] == 199  # oldest dropped: the newest always arrives


def test_latest_wins_and_inline_observers_see_every_tick_of_a_loop():
    robot = PaperRobot()
    desc = robot.description
    stream = StateStream()
    ticks = stream.attach(Ticks())
    latest = stream.subscribe(maxlen=1)
    runner = InStepSlam(SlamEngine(SlamConfig.for_lidar_360()))
    stack = CommandStack([ScriptSource(parse_commands("0 power_on\n0.5 forward 0.1\n"))])
    loop = ControlLoop(robot, GaitEngine(desc.geometry(), desc.gait_params()), stack, runner, stream, np.zeros(3),
                       LoopConfig(duration_s=4.0, map_period_s=1.0))
    rec = loop.run()
    stream.close()
    seen = ticks.seen
    assert ticks.closed and [s.tick for s in seen] == list(range(1, rec.ticks + 1)) and rec.ticks == 200
    assert latest.drain() == [seen[-1]] and latest.dropped == rec.ticks - 1
    assert sum(len(s.scans) for s in seen) == len(rec.scan_stamps) == seen[-1].scan_seq == 20
    assert seen[-1].latest_scan.scan.stamp == rec.scan_stamps[-1]
    # the map is refreshed at its own rate, every map_period_s of robot time once SLAM has a pose
    map_ticks = [s.tick for a, s in zip(seen, seen[1:]) if s.map_seq != a.map_seq]
    assert 3 <= len(map_ticks) <= 4 and seen[-1].map is runner.latest_map
    assert np.all(np.diff(map_ticks) == 50)
    # the pose: the latest SLAM pose composed with the odometry since its scan
    s = seen[-1]
    odom_then = loop.odom.at(s.slam_stamp)
    expect = se2.compose(s.slam_pose, se2.relative(odom_then, loop.odom.pose[-1]))
    assert np.allclose(s.pose, expect) and s.slam_seq == len(runner.results)
    assert s.status["loop_closures"] == 0 and s.status["dropped_scans"] == 0 and s.truth is None
    assert s.source == "<commands>" and s.powered and s.mapping


def test_scan_events_carry_the_covariance_of_the_motion_since_the_previous_scan():
    """Walking on, the gait's dead-reckoning covariance grows without bound; the prior each scan
    gets (and so the matcher's search window) must follow the increment, which stays level."""
    robot = PaperRobot()
    desc = robot.description
    stream = StateStream()
    ticks = stream.attach(Ticks())
    gait = GaitEngine(desc.geometry(), desc.gait_params())
    stack = CommandStack([ScriptSource(parse_commands("0 power_on\n0.5 forward 0.1\n"))])
    loop = ControlLoop(robot, gait, stack, InStepSlam(SlamEngine(SlamConfig.for_lidar_360())), stream, np.zeros(3),
                       LoopConfig(duration_s=30.0))
    loop.run()
    events = [e for s in ticks.seen for e in s.scans if e.scan.stamp > 5.0]  # walking at speed
    traces = np.array([np.trace(e.odom_cov[:2, :2]) for e in events])
    cumulative = np.trace(gait.odometry()[1][:2, :2])
    assert len(events) > 100 and np.all(traces > 0)
    assert traces[-10:].mean() < 1.5 * traces[:10].mean()  # level, not growing with the distance walked
    assert cumulative > 20 * traces.max()  # what the loop passed before: the whole walk's uncertainty
