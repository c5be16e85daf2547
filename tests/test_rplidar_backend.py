"""The real backend's lidar input: the real adafruit_rplidar against a pty RPLidar emulator."""

import time

import numpy as np
import pytest

from spider.description import load_description
from spider_real.lidar_input import LidarInput, RevolutionCheck
from spider_real.robot import RealRobot
from tests.fakes.pca9685_bus import FakeI2CBus
from tests.fakes.rplidar_emulator import PtySerial, RPLidarEmulator


@pytest.fixture
def emulator(request):
    emu = RPLidarEmulator(rate_hz=10.0, range_max_m=2.6, **getattr(request, "param", {}))
    yield emu
    emu.close()


def open_input(emu, **kw):
    lidar = LidarInput(emu.port, serial_factory=PtySerial, timeout_s=0.25, **kw)
    lidar.start()
    return lidar


def collect(lidar, seconds):
    time.sleep(seconds)
    return lidar.scans()


def assert_scan_matches_room(scan, emu):
    assert 355 <= len(scan.angles) <= 360
    assert np.all(np.diff(scan.angles) > 0) and 0 <= scan.angles[0] and scan.angles[-1] < 2 * np.pi
    truth = emu.expected_range_m(scan.angles)
    hit = truth <= 2.6 - 0.01
    np.testing.assert_allclose(scan.ranges[hit], truth[hit], atol=1e-3)  # 1/64 deg, 0.25 mm quantisation
    assert np.all(np.isnan(scan.ranges[truth > 2.6 + 0.01]))  # no return beyond the range
    assert np.isnan(scan.ranges).sum() > 10  # the emulated room does have far corners
    assert 0 <= scan.offsets.min() < 0.005 and 0.06 < scan.offsets.max() < 0.14  # one 10 Hz turn
    assert set(np.unique(scan.quality[hit])) == {47}


def test_scans_have_ccw_angles_and_metric_ranges_of_the_emulated_room(emulator):
    lidar = open_input(emulator)
    scans = collect(lidar, 1.0)
    lidar.stop()
    assert len(scans) >= 5
    for scan in scans:
        assert_scan_matches_room(scan, emulator)
    stamps = [s.stamp for s in scans]
    assert np.all(np.diff(stamps) > 0.07)
    assert lidar.recovery_count == 0
    assert emulator.motor_pwm == 0 and 0xF0 in emulator.commands  # motor started, then stopped
    assert 0x20 in emulator.commands and 0x82 not in emulator.commands  # standard scan, never express


@pytest.mark.parametrize("emulator", [{"stale_stream": True}], indirect=True)
def test_a_stale_stream_at_start_is_recovered_from(emulator):
    lidar = open_input(emulator)
    scans = collect(lidar, 1.0)
    lidar.stop()
    assert lidar.recoveries["stale_stream"] >= 1
    assert len(scans) >= 4
    for scan in scans:
        assert_scan_matches_room(scan, emulator)


def test_a_stall_in_mid_scan_and_a_silent_sensor_are_recovered_and_no_half_revolution_is_published(emulator):
    lidar = open_input(emulator)
    collect(lidar, 0.45)
    emulator.stall(0.8)
    scans = collect(lidar, 1.8)
    lidar.stop()
    assert lidar.recoveries["stall"] >= 1  # "Wrong body size" in mid-scan
    assert lidar.recoveries["no_descriptor"] >= 1  # "Descriptor length mismatch" while it stays silent
    assert len(scans) >= 5
    for scan in scans:
        assert_scan_matches_room(scan, emulator)


def recoveries_then_scans(lidar, disturb):
    """Start the stream, ``disturb()`` it, then (recovery counts 0.4 s later, the scans of the next 0.5 s)."""
    collect(lidar, 0.35)
    disturb()
    collect(lidar, 0.4)
    recoveries = lidar.recoveries.copy()
    scans = collect(lidar, 0.5)
    lidar.stop()
    return recoveries, scans


def test_garbage_on_the_line_causes_a_resync_not_a_crash(emulator):
    recoveries, scans = recoveries_then_scans(open_input(emulator), lambda: emulator.inject_garbage(7))
    assert recoveries["garbage"] >= 1
    assert len(scans) >= 3
    for scan in scans:
        assert_scan_matches_room(scan, emulator)


def test_a_valid_looking_start_node_in_mid_revolution_drops_that_revolution_never_publishes_halves(emulator):
    lidar = open_input(emulator)
    collect(lidar, 0.35)
    published, injected = [], 0
    for _ in range(4):  # noise that passes the library's checks, start flag set, framing intact
        emulator.inject_start_node()
        injected += 1
        published += collect(lidar, 0.3)
    published += collect(lidar, 0.3)
    lidar.stop()
    assert len(published) >= 6
    for scan in published:
        assert_scan_matches_room(scan, emulator)  # whole turns only, offsets spanning one 10 Hz turn
    assert lidar.recovery_count == 0  # nothing the library could see: no exception, no resync
    assert lidar.rejected["coverage"] >= injected  # the half before the noise: 180 of 360 deg
    assert sum(lidar.rejected.values()) >= 2 * injected  # and the half after it: the whole turn is dropped, counted


def test_a_full_input_buffer_is_cleared_and_the_scan_restarted(emulator):
    recoveries, scans = recoveries_then_scans(open_input(emulator, max_buffer_nodes=100), lambda: emulator.flood(600))
    assert recoveries["buffer_overflow"] >= 1
    assert len(scans) >= 3
    assert_scan_matches_room(scans[-1], emulator)


def test_the_real_robot_serves_scans_from_its_serial_port(emulator):
    robot = RealRobot(load_description(), i2c=FakeI2CBus(), lidar_port=emulator.port, serial_factory=PtySerial,
                      lidar_timeout_s=0.25, ramp_stagger_s=0.0)
    time.sleep(0.7)
    scans = robot.scans()
    robot.close()
    assert len(scans) >= 3
    assert_scan_matches_room(scans[-1], emulator)
    assert robot.status()["lidar_recoveries"] == {}


def test_a_whole_sweep_read_in_a_burst_of_2_ms_is_not_a_revolution_and_a_real_speed_change_is_followed():
    check = RevolutionCheck()
    turn = (np.arange(360) + 0.3) % 360.0  # clockwise degrees, in acquisition order
    assert check(turn, 0.0015) == "period"  # no history: a 1.5 ms period is never one turn
    for _ in range(3):
        assert check(turn, 0.1) is None
    assert check(turn, 0.002) == "period" and check(turn, 0.16) == "period"
    assert check(turn[:180], 0.05) == "coverage"
    assert check(np.r_[turn[:100], 231.0, turn[100:]], 0.1) == "order"  # one node off its place
    slower = (np.arange(720) * 0.5) % 360.0  # motor slowed to half: twice the samples, twice the period
    verdicts = [check(slower, 0.2) for _ in range(6)]
    assert verdicts[0] == "samples" and verdicts[-1] is None  # the history follows within a few turns
