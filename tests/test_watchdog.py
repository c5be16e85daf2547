"""The robot-side watchdog over the link: hold at 0.5 s, staged power-down at 2 s, latched until re-armed.

Measured on the wall clock at the PCA9685 registers (fake I2C bus, real driver). The watchdog never
acts early (it compares the same monotonic clock); how late it acts depends on how soon the loaded
machine runs the server's thread, so lateness is allowed up to LATE_S and the tests wait for the
state they need (up to WAIT_S) instead of sleeping a fixed time.
"""

import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest

from spider.robot.description import load_description, neutral_joints
from spider.link.server import LinkServer
from spider.link.station import StationRobot
from spider.link.watchdog import Watchdog, WatchdogConfig, rest_joints
from spider.robot.servo import ServoLayer
from spider_real.robot import RealRobot
from spider_real.emulators.pca9685_bus import FakeI2CBus

KEY = bytes(range(50, 82))
DESC = load_description()
EARLY_S = 0.005  # float noise only: an event is stamped at the tick that first sees the timeout
LATE_S = 0.5  # a 50 Hz tick of a thread on a loaded 2-core machine (seen: 0.1 s at load 12)
WAIT_S = 5.0


def within(dt_s: float) -> bool:
    """An event this long after its due time is on time: never early, at most LATE_S late."""
    return -EARLY_S <= dt_s <= LATE_S


def wait_for(predicate, timeout_s: float = WAIT_S) -> None:
    """Poll until ``predicate()``; fails the test after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"timed out after {timeout_s} s"
        time.sleep(0.01)


@contextmanager
def served(config):
    """(bus, robot, server, station): a link server with this watchdog over a fake bus, stopped on exit."""
    bus = FakeI2CBus()
    robot = RealRobot(DESC, i2c=bus, lidar_port=None, ramp_stagger_s=0.0, hold_before_off_s=0.0)
    server = LinkServer(robot, KEY, watchdog=config)
    thread = threading.Thread(target=server.serve, daemon=True)
    thread.start()
    station = StationRobot(f"udp://127.0.0.1:{server.address[1]}", key=KEY)
    try:
        yield bus, robot, server, station
    finally:
        station.close()
        server.stop()
        thread.join(timeout=2)
        server.close()
        robot.close()


def command_neutral(station):
    station.command_joints(neutral_joints(DESC))
    time.sleep(0.1)


def walk_then_go_silent(station, seconds=0.4):
    station.set_servo_power(True)
    q = neutral_joints(DESC)
    for i in range(int(seconds * 50)):
        q2 = q.copy()
        q2[:, 1] += 0.1 * np.sin(0.3 * i)
        station.command_joints(q2)
        time.sleep(0.02)


def test_no_command_for_half_a_second_holds_and_for_two_seconds_powers_down():
    with served(WatchdogConfig(hold_after_s=0.5, power_down_after_s=2.0, sit_down_s=0.0)) as (bus, robot, server, station):
        walk_then_go_silent(station)
        wait_for(lambda: server.watchdog.state == "off" and len(bus.led_writes(since=server.applied[-1][2] + 1e-6)) >= 32)
        t_last = server.applied[-1][2]
        events = dict((s, t) for t, s in server.watchdog.events)
        assert within(events["hold"] - t_last - 0.5)
        assert within(events["off"] - t_last - 2.0)
        writes = bus.led_writes(since=t_last + 1e-6)
        assert len(writes) == 32 and all(w.data[3] & 0x10 for w in writes)  # only the full-off writes
        assert writes[0].t >= events["off"] and within(writes[0].t - t_last - 2.0)  # nothing changed during the hold
        assert all(p is None for p in bus.pulses().values())
        wait_for(lambda: station.status()["power"] is False)  # the next status datagram after the power-down
        status = station.status()
        assert status["power"] is False and status["latched"] and status["trips"] == {"hold": 1, "power_down": 1}


def test_commands_resume_from_hold_but_a_power_down_is_latched_until_rearmed():
    # 1.7 s between hold and power-down: room for a late thread to see the hold before the power-down
    with served(WatchdogConfig(hold_after_s=0.3, power_down_after_s=2.0, sit_down_s=0.0)) as (bus, robot, server, station):
        walk_then_go_silent(station, 0.2)
        wait_for(lambda: server.watchdog.state != "ok")
        assert server.watchdog.state == "hold"
        command_neutral(station)
        wait_for(lambda: server.watchdog.state != "hold")
        assert server.watchdog.state == "ok" and server.powered
        wait_for(lambda: server.watchdog.state == "off")
        assert not server.powered
        n = len(bus.led_writes())
        station.set_servo_power(True)  # still asking for power: ignored while latched
        command_neutral(station)
        assert len(bus.led_writes()) == n and server.ignored_latched >= 1
        station.set_servo_power(False)  # re-arm
        station.set_servo_power(True)
        command_neutral(station)
        assert server.powered and sum(p is not None for p in bus.pulses().values()) == 24


def test_the_power_down_is_staged_sitting_the_body_down_before_switching_off():
    with served(WatchdogConfig(hold_after_s=0.5, power_down_after_s=1.0, sit_down_s=0.4)) as (bus, robot, server, station):
        walk_then_go_silent(station, 0.2)
        wait_for(lambda: server.watchdog.state == "off" and all(p is None for p in bus.pulses().values()))
        t_last = server.applied[-1][2]
        events = dict((s, t) for t, s in server.watchdog.events)
        assert within(events["sitting"] - t_last - 1.0) and within(events["off"] - events["sitting"] - 0.4)
        moving = [w for w in bus.led_writes(since=t_last + 1e-6) if not w.data[3] & 0x10]
        assert len(moving) > 24 and all(events["sitting"] - 0.03 <= w.t <= events["off"] + 0.03 for w in moving)
        rest_ticks = ServoLayer(DESC).joints_to_ticks(rest_joints(DESC, server.watchdog.config.rest_body_height_m))
        np.testing.assert_array_equal(robot.layer.last_ticks, rest_ticks)  # the last pose before power-off
        assert all(p is None for p in bus.pulses().values())


def test_watchdog_state_machine_on_a_given_clock():
    wd = Watchdog(WatchdogConfig(hold_after_s=0.5, power_down_after_s=2.0, sit_down_s=1.0))
    wd.command(10.0, powered=True)
    assert [wd.update(t) for t in (10.4, 10.5, 11.9, 12.0, 12.5, 13.0)] == ["ok", "hold", "hold", "sitting", "sitting", "off"]
    assert wd.sit_fraction(12.5) == pytest.approx(0.5)
    assert dict(wd.trips) == {"hold": 1, "power_down": 1}


def test_watchdog_timing_is_validated():
    with pytest.raises(ValueError, match="hold_after_s"):
        WatchdogConfig(hold_after_s=3.0, power_down_after_s=2.0)
