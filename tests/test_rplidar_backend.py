"""The real backend's lidar input: the real adafruit_rplidar against a pty RPLidar emulator."""

import math
import time

import numpy as np
import pytest

from spider.robot.description import load_description
from spider.errors import ConfigError
from spider.robot.lidar_mode import in_sector
from spider_real.lidar_input import LidarInput, RevolutionCheck
from spider_real.robot import RealRobot
from spider_real.emulators.pca9685_bus import FakeI2CBus
from spider_real.emulators.rplidar_emulator import PtySerial, RPLidarEmulator


@pytest.fixture
def emulator(request):
    # 10 turns/s of 200 samples: 2000 samples/s, 10 kB/s, as an A1 sends (a 115200 baud line carries 11.5 kB/s)
    emu = RPLidarEmulator(**{"rate_hz": 10.0, "samples_per_rev": 200, "range_max_m": 2.6, **getattr(request, "param", {})})
    yield emu
    emu.close()


def open_input(emu, **kw):
    lidar = LidarInput(emu.port, serial_factory=PtySerial, timeout_s=0.25, **kw)
    lidar.start()
    return lidar


def collect(lidar, seconds):
    time.sleep(seconds)
    return lidar.scans()


def assert_scan_matches_room(scan, emu, samples=200, period_s=0.1):
    assert samples - 5 <= len(scan.angles) <= samples
    assert np.all(np.diff(scan.angles) > 0) and 0 <= scan.angles[0] and scan.angles[-1] < 2 * np.pi
    truth = emu.expected_range_m(scan.angles)
    hit = truth <= 2.6 - 0.01
    np.testing.assert_allclose(scan.ranges[hit], truth[hit], atol=1e-3)  # 1/64 deg, 0.25 mm quantisation
    assert np.all(np.isnan(scan.ranges[truth > 2.6 + 0.01]))  # no return beyond the range
    assert np.isnan(scan.ranges).sum() > 10  # the emulated room does have far corners
    assert 0 <= scan.offsets.min() < 0.005 and 0.6 * period_s < scan.offsets.max() < 1.4 * period_s  # one turn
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
    for _ in range(3):  # noise that passes the library's checks, start flag set, framing intact
        emulator.inject_start_node()
        injected += 1
        published += collect(lidar, 0.3)
    published += collect(lidar, 0.3)
    lidar.stop()
    assert len(published) >= 4
    for scan in published:
        assert_scan_matches_room(scan, emulator)  # whole turns only, offsets spanning one 10 Hz turn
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


def test_a_whole_sweep_read_in_a_burst_of_2_ms_gets_the_motor_period_and_a_real_speed_change_is_followed():
    check = RevolutionCheck()
    turn = (np.arange(360) + 0.3) % 360.0  # clockwise degrees, in acquisition order
    assert check(turn, 0.0015)[0] == "period"  # no history: a 1.5 ms period is never one turn
    verdicts = [check(turn, p) for p in (0.1, 0.11, 0.09)]
    assert [v[0] for v in verdicts] == [None] * 3
    np.testing.assert_allclose([v[1] for v in verdicts], [0.1, 0.105, 0.1])  # the median of the periods so far
    assert check(turn, 0.002) == (None, 0.1)  # read late, in one burst: the offsets still span 0.1 s
    assert check(turn[:180], 0.05)[0] == "coverage"
    assert check(np.r_[211.0, turn[180:]], 0.05)[0] == "coverage"  # the half after a false start node
    assert check(np.r_[turn[:100], 231.0, turn[100:]], 0.1)[0] is None  # one stray node inside a whole turn
    slower = (np.arange(720) * 0.5) % 360.0  # motor slowed to half: twice the samples, twice the period
    verdicts = [check(slower, 0.2)[0] for _ in range(6)]
    assert verdicts[0] == "samples" and verdicts[-1] is None and check.period_s == 0.2  # followed within a few turns


A2 = 0x28  # GET_INFO model byte of an RPLidar A2 (major model 2 in the high nibble)


@pytest.mark.parametrize("emulator", [{"model": A2}], indirect=True)
def test_on_an_a2_the_rate_is_set_by_motor_pwm_and_the_revolutions_follow(emulator):
    lidar = open_input(emulator)
    before = collect(lidar, 0.6)
    first = lidar.mode()
    assert first.adjustable and "A2" in first.note and first.samples_per_rev == 200
    info = lidar.set_mode(6.0, None)
    assert info.rate_hz == 6.0  # asked for; measured once the motor has turned at it
    collect(lidar, 0.5)  # the turn under way and the one the speed changed in
    after = collect(lidar, 1.2)
    mode = lidar.mode()
    with pytest.raises(ConfigError, match="5-15 Hz"):
        lidar.set_mode(16.0, (0.0, 1.0))
    lidar.stop()
    assert emulator.rate_hz == 0.0 and 396 in emulator_pwms(emulator)  # PWM 396 = 6 Hz x 66 was sent
    for scan in before[-2:]:
        assert_scan_matches_room(scan, emulator, samples=200)
    assert len(after) >= 4
    for scan in after:  # 2000 samples/s at 6 Hz: 333 per turn, over 1/6 s
        assert_scan_matches_room(scan, emulator, samples=333, period_s=1 / 6)
    assert mode.samples_per_rev == 333 and mode.sector is None
    assert mode.rate_hz < 0.8 * first.rate_hz  # measured from the reader's clock (10 -> 6 Hz when it keeps up)
    assert lidar.mode().sector is None  # the refused call changed nothing


def emulator_pwms(emu):
    return emu.pwm_history


def test_on_an_a1_the_rate_is_fixed_and_said_so_while_the_sector_is_cut_in_software(emulator):
    lidar = open_input(emulator)
    collect(lidar, 0.4)
    with pytest.raises(ConfigError, match="fixed"):
        lidar.set_mode(8.0, None)
    info = lidar.set_mode(None, (-math.pi / 2, math.pi / 2))
    assert not info.adjustable and "A1" in info.note and "fixed" in info.note
    collect(lidar, 0.25)
    scans = collect(lidar, 0.6)
    lidar.stop()
    assert 0x20 in emulator.commands and set(emulator_pwms(emulator)) <= {0, 660}  # no other PWM was sent
    assert len(scans) >= 3
    for scan in scans:
        assert 97 <= len(scan.angles) <= 101 and np.all(in_sector(scan.angles, (-math.pi / 2, math.pi / 2)))
        assert np.all(np.diff(scan.angles) > 0)
        truth = emulator.expected_range_m(scan.angles)
        hit = truth <= 2.6 - 0.01
        np.testing.assert_allclose(scan.ranges[hit], truth[hit], atol=1e-3)
        assert scan.offsets.min() == 0.0


@pytest.mark.parametrize("emulator", [{"model": A2}], indirect=True)
def test_the_real_robot_carries_the_lidar_mode_and_reports_it_in_its_status(emulator):
    robot = RealRobot(load_description(), i2c=FakeI2CBus(), lidar_port=emulator.port, serial_factory=PtySerial,
                      lidar_timeout_s=0.25, ramp_stagger_s=0.0)
    info = robot.set_lidar_mode(8.0, (2.5, -2.5))
    time.sleep(0.8)
    scans = robot.scans()
    status = robot.status()["lidar_mode"]
    robot.close()
    assert info.adjustable and info.sector == (2.5, -2.5)
    assert status["sector"] == [2.5, -2.5] and status["adjustable"] and status["samples_per_rev"] == 250  # 2000/s at 8 Hz
    assert len(scans) >= 3 and all(np.all((s.angles >= 2.5) & (s.angles <= 2 * np.pi - 2.5)) for s in scans)
    assert RealRobot(load_description(), i2c=FakeI2CBus(), lidar_port=None).lidar_mode().note.startswith("no lidar")
