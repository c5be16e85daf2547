"""The control loop paced by the wall clock on the real backend (register-level fake PCA9685 bus,
pty RPLidar emulator driven by the real drivers): 50 Hz ticks, scans into SLAM beside the loop,
overruns counted."""

from __future__ import annotations

import time

import numpy as np
import pytest

from gait.engine import GaitEngine
from slam import SlamConfig, SlamEngine
from spider.runtime.command_file import parse_commands
from spider.runtime.command_source import CommandStack, ScriptSource
from spider.robot.description import load_description
from spider.runtime.loop import ControlLoop, LoopConfig
from spider.runtime.scan_feed import PoseHistory
from spider.estimators.slam_runner import ThreadedSlam
from spider.runtime.stream import StateStream
from spider_real.robot import RealRobot
from spider_real.emulators.pca9685_bus import FakeI2CBus
from spider_real.emulators.rplidar_emulator import PtySerial, RPLidarEmulator


class SlowOnce(ScriptSource):
    """A command file source whose answer at ``slow_at`` takes 60 ms (three ticks)."""

    def __init__(self, commands, slow_at: float) -> None:
        super().__init__(commands)
        self.slow_at, self.done_slow = slow_at, False

    def command(self, t: float):
        if t >= self.slow_at and not self.done_slow:
            self.done_slow = True
            time.sleep(0.06)
        return super().command(t)


@pytest.fixture
def real_robot():
    emu = RPLidarEmulator(rate_hz=10.0, range_max_m=2.6)
    bus = FakeI2CBus()
    robot = RealRobot(load_description(), i2c=bus, lidar_port=emu.port, serial_factory=PtySerial,
                      lidar_timeout_s=0.25, ramp_stagger_s=0.0)
    yield robot, bus
    robot.close()
    emu.close()


def test_the_wall_clock_loop_ticks_at_50_hz_feeds_slam_and_counts_an_overrun(real_robot):
    robot, bus = real_robot
    d = robot.description
    gait = GaitEngine(d.geometry(), d.gait_params())
    source = SlowOnce(parse_commands("0 power_on\n0.3 forward 0.1\n2.5 stop\n"), slow_at=1.0)
    slam = ThreadedSlam(SlamEngine(SlamConfig.for_lidar_360()))
    stream = StateStream()
    sub = stream.subscribe(maxlen=1000)
    loop = ControlLoop(robot, gait, CommandStack([source]), slam, stream, np.zeros(3), LoopConfig(duration_s=2.5, pace="wall"))
    writes_before = sum(1 for tr in bus.log if tr.kind == "write")
    record = loop.run()
    slam.finish()
    snaps = sub.drain()
    assert 2.49 < record.sim_s < 2.6 and 2.4 < record.wall_s < 4.0  # paced by the wall clock (generous: a loaded 2-core machine)
    assert record.overruns >= 1  # the slow tick was counted ...
    assert 50 <= record.ticks < 125  # ... and the schedule skipped ahead instead of bunching ticks (a loaded machine skips more)
    assert len(record.scan_stamps) >= 15 and len(slam.results) + slam.dropped == len(record.scan_stamps)
    assert record.falls is None  # no ground truth on the robot
    assert sum(1 for tr in bus.log if tr.kind == "write") - writes_before > 100  # joint targets went to the boards
    # one snapshot per tick, in order, with the backend's status and no ground truth
    assert len(snaps) == record.ticks and [s.tick for s in snaps] == list(range(1, record.ticks + 1))
    assert sum(len(s.scans) for s in snaps) == len(record.scan_stamps) == snaps[-1].scan_seq
    assert snaps[-1].status["overruns"] == record.overruns and snaps[-1].status["backend"]["power"]
    assert all(s.truth is None for s in snaps) and snaps[-1].slam_pose is not None


def test_pose_history_interpolates_between_ticks_the_short_way_round():
    h = PoseHistory()
    h.add(0.0, (0.0, 0.0, 3.1))
    h.add(1.0, (1.0, 2.0, -3.1))
    mid = h.at(0.5)
    assert np.allclose(mid[:2], [0.5, 1.0], atol=0.02) and abs(abs(mid[2]) - np.pi) < 1e-6
    assert np.allclose(h.at(-1.0), [0.0, 0.0, 3.1]) and np.allclose(h.at(5.0), [1.0, 2.0, -3.1])
