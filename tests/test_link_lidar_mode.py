"""Lidar mode over the link on loopback: a signed LIDAR_MODE request from the station, applied by the
server to its backend (the MuJoCo twin: the samples per revolution change), reported in the status;
bad requests are dropped and counted, and a lossy path only delays it (the station resends)."""

import math
import threading
import time

import numpy as np
import pytest

from spider.robot.description import load_description
from spider.errors import ConfigError
from spider.robot.lidar_mode import in_sector
from spider.link.protocol import MsgType, Signer
from spider.link.server import LinkServer
from spider.link.station import StationRobot
from spider.link.watchdog import WatchdogConfig
from spider_real.robot import RealRobot
from spider_sim.robot import SimRobot
from tests.fakes.lossy_udp import LossyProxy
from spider_real.emulators.pca9685_bus import FakeI2CBus

KEY = bytes(range(7, 39))
PATIENT = WatchdogConfig(hold_after_s=5.0, power_down_after_s=10.0)
FRONT = (-math.pi / 2, math.pi / 2)


def serve(robot):
    server = LinkServer(robot, KEY, watchdog=PATIENT, backend_name="sim")
    thread = threading.Thread(target=server.serve, daemon=True)
    thread.start()
    return server, thread


@pytest.fixture
def served_sim():
    robot = SimRobot(world="room", seed=2, lidar=True)
    server, thread = serve(robot)
    yield server
    server.stop()
    thread.join(timeout=2)
    server.close()


def wait_for(cond, timeout=3.0):
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError("timed out")
        time.sleep(0.01)


def test_a_lidar_mode_request_reaches_the_sim_and_its_scans_change(served_sim):
    station = StationRobot(f"udp://127.0.0.1:{served_sim.address[1]}", key=KEY)
    assert station.lidar_mode().samples_per_rev == 360 and station.lidar_mode().adjustable
    asked = station.set_lidar_mode(10.0, FRONT)
    assert asked.rate_hz == 10.0 and asked.sector == FRONT
    wait_for(lambda: not station.lidar_mode_pending and station.lidar_mode().rate_hz == 10.0)
    mode = station.lidar_mode()
    assert mode.samples_per_rev == 198 and mode.sector == FRONT  # the robot's report, not the request
    station.scans()
    time.sleep(0.25)  # the revolution under way when the rate changed, and its chunks in flight
    station.scans()
    time.sleep(0.6)
    scans = station.scans()
    station.close()
    assert len(scans) >= 3
    for scan in scans:  # half of 198 samples, all in the front sector
        assert 97 <= len(scan.angles) <= 100 and np.all(in_sector(scan.angles, FRONT))
    assert served_sim.status()["lidar_mode_error"] == ""


def test_bad_lidar_mode_requests_are_dropped_counted_and_change_nothing(served_sim):
    station = StationRobot(f"udp://127.0.0.1:{served_sim.address[1]}", key=KEY)
    with pytest.raises(ConfigError, match="sector"):  # checked at the station: nothing sent
        station.set_lidar_mode(None, (0.0, float("nan")))
    with pytest.raises(ConfigError, match="rate_hz"):
        station.set_lidar_mode(float("inf"), None)
    assert served_sim.verifier.counters["nan"] == 0
    peer = Signer(KEY, link_id=201)  # a paired peer sending what a buggy station might
    raw = station.sock  # already connected to the server
    bodies = {
        "nan": [{"n": 1, "rate": float("nan"), "sector": None}, {"n": 2, "rate": None, "sector": [0.0, float("inf")]}],
        "bad_body": [{"n": 3, "rate": "fast", "sector": None}, {"n": 4, "rate": None, "sector": [1.0]}, {"rate": 5.0}],
        "out_of_range": [{"n": 5, "rate": None, "sector": [1.0, 1.0]}, {"n": 6, "rate": 40.0, "sector": None}],
    }
    for group in bodies.values():
        for body in group:
            raw.send(peer.pack(MsgType.LIDAR_MODE, body))
    time.sleep(0.3)
    counts = served_sim.verifier.counters
    for reason, group in bodies.items():
        assert counts[reason] >= len(group), reason
    assert "outside the motor's range 2-10 Hz" in served_sim.lidar_mode_error  # the last one's reason
    mode = served_sim.robot.lidar_mode()
    assert (mode.rate_hz, mode.sector, mode.samples_per_rev) == (5.5, None, 360)  # nothing changed
    wait_for(lambda: station.status().get("lidar_mode_error", "") != "")  # the station sees why
    station.close()


def test_over_a_lossy_path_the_request_is_resent_until_the_robot_reports_it(served_sim):
    proxy = LossyProxy(served_sim.address, loss=0.6, duplicate=0.3, reorder=0.2, seed=4)
    station = StationRobot(f"udp://127.0.0.1:{proxy.address[1]}", key=KEY)
    station.set_lidar_mode(4.0, (2.5, -2.5))
    wait_for(lambda: not station.lidar_mode_pending, timeout=5.0)
    mode = station.lidar_mode()
    station.close()
    proxy.close()
    assert mode.rate_hz == 4.0 and mode.samples_per_rev == 495 and mode.sector == (2.5, -2.5)
    assert served_sim.robot.lidar_mode().rate_hz == 4.0


def test_a_real_robot_with_no_lidar_refuses_and_the_station_is_told():
    robot = RealRobot(load_description(), i2c=FakeI2CBus(), lidar_port=None, ramp_stagger_s=0.0, hold_before_off_s=0.0)
    server, thread = serve(robot)
    station = StationRobot(f"udp://127.0.0.1:{server.address[1]}", key=KEY)
    assert not station.lidar_mode().adjustable and "no lidar" in station.lidar_mode().note
    with pytest.raises(ConfigError, match="fixed"):  # the robot's report says the rate cannot be set
        station.set_lidar_mode(8.0, None)
    station.set_lidar_mode(None, FRONT)  # the sector is asked for; the robot refuses: it has no lidar
    wait_for(lambda: not station.lidar_mode_pending)
    assert "without a lidar" in station.status()["lidar_mode_error"] and server.verifier.counters["out_of_range"] == 1
    station.close()
    server.stop()
    thread.join(timeout=2)
    server.close()
    robot.close()
