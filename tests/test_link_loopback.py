"""The link on loopback: a lossy, reordering, duplicating path, bad datagrams, link loss.

The robot end is LinkServer hosting RealRobot on the register-level fake I2C bus, so "what
reached the servos" is read from the PCA9685 registers the real driver wrote.
"""

import socket
import threading
from dataclasses import replace
import time

import msgpack
import numpy as np
import pytest

from spider.robot.description import load_description, neutral_joints
from spider.errors import BackendError, JointTargetError
from spider.link.protocol import HEADER, MAGIC, MsgType, Signer, header_fields, sign
from spider.link.server import LinkServer
from spider.link.station import StationRobot
from spider.link.watchdog import WatchdogConfig
from spider.robot.servo import ServoLayer
from spider_real.robot import RealRobot
from tests.fakes.lossy_udp import LossyProxy
from spider_real.emulators.pca9685_bus import FakeI2CBus

KEY = bytes(range(100, 132))
DESC = load_description()
PATIENT = WatchdogConfig(hold_after_s=5.0, power_down_after_s=10.0)


@pytest.fixture
def served():
    bus = FakeI2CBus()
    robot = RealRobot(DESC, i2c=bus, lidar_port=None, ramp_stagger_s=0.0, hold_before_off_s=0.0)
    server = LinkServer(robot, KEY, watchdog=PATIENT)
    thread = threading.Thread(target=server.serve, daemon=True)
    thread.start()
    yield server, bus
    server.stop()
    thread.join(timeout=2)
    server.close()
    robot.close()


def off_registers(bus):
    return {(a, ch): chip.on_off(ch)[1] for a, chip in bus.chips.items() for ch in range(16)}


def expected_registers(q):
    ticks = ServoLayer(DESC).joints_to_ticks(q)
    out = {}
    for leg in range(8):
        for j in range(3):
            out[(DESC.boards[DESC.board_index[leg, j]].address, int(DESC.channel[leg, j]))] = int(ticks[leg, j])
    return out


def wait_for(cond, timeout=2.0):
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError("timed out")
        time.sleep(0.01)


def test_with_loss_reordering_and_duplicates_the_robot_acts_only_on_the_newest_setpoint(served):
    server, bus = served
    proxy = LossyProxy(server.address, loss=0.2, duplicate=0.2, reorder=0.2, seed=1)
    station = StationRobot(f"udp://127.0.0.1:{proxy.address[1]}", key=KEY)
    base = neutral_joints(DESC)
    q_of_seq = {}
    station.set_servo_power(True)
    time.sleep(0.05)
    for i in range(300):
        q = base.copy()
        q[:, 0] += 0.3 * np.sin(0.05 * i)  # every coxa sweeps: each setpoint is distinct in ticks
        station.command_joints(q)
        q_of_seq[station.signer.seq] = q
        time.sleep(0.002)
    time.sleep(0.3)
    delivered = [header_fields(d)["seq"] for d in proxy.delivered if header_fields(d)["type"] == MsgType.SETPOINT]
    applied = [seq for seq, _, _ in server.applied if seq in q_of_seq]
    running_max, newest = set(), 0
    for seq in delivered:
        if seq > newest:
            running_max.add(seq)
            newest = seq
    assert proxy.lost > 30 and len(delivered) > len(set(delivered))  # the faults did happen
    assert applied == sorted(set(applied)) and set(applied) <= running_max  # never an older setpoint
    assert applied[-1] == max(delivered)
    assert server.verifier.counters["duplicate"] > 10 and server.verifier.counters["stale"] > 10
    registers = off_registers(bus)
    for key, ticks in expected_registers(q_of_seq[applied[-1]]).items():
        assert registers[key] == ticks
    station.close()
    proxy.close()


def craft(body: bytes, *, key=KEY, version=1, flags=1, kind=MsgType.SETPOINT, link_id=77, seq=1, sign_us=None, sig=None):
    head = HEADER.pack(MAGIC, version, flags, int(kind), link_id, seq, time.monotonic(), sign_us or int(time.time() * 1e6))
    data = head + body
    return data + (sig if sig is not None else sign(key, data) if key else b"")


def setpoint_body(q):
    return msgpack.packb({"p": True, "q": np.asarray(q, "<f8").tobytes()}, use_bin_type=True)


def test_every_kind_of_bad_datagram_is_dropped_counted_and_reaches_no_servo(served):
    server, bus = served
    station = StationRobot(f"udp://127.0.0.1:{server.address[1]}", key=KEY)
    q = neutral_joints(DESC)
    station.set_servo_power(True)
    station.command_joints(q)
    wait_for(lambda: server.powered and server.commands_applied >= 1)
    time.sleep(0.05)
    n0 = server.commands_applied
    attacker = Signer(KEY, link_id=200)
    old = attacker.pack(MsgType.SETPOINT, {"p": True, "q": (q + 0.2).astype("<f8").tobytes()})
    captured = attacker.pack(MsgType.SETPOINT, {"p": True, "q": (q + 0.1).astype("<f8").tobytes()})
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.sendto(captured, server.address)  # a valid datagram, seen by an eavesdropper
    wait_for(lambda: server.commands_applied > n0)
    before = off_registers(bus)
    t0 = time.monotonic()
    nan_q, far_q = q.copy(), q.copy()
    nan_q[3, 1] = np.nan
    far_q[6, 2] = DESC.joint_upper_rad[6, 2] + 0.5
    rng = np.random.default_rng(5)
    bad = {
        "malformed": [craft(b"\xc1\xc1"), craft(b"\x92\x01\x02"), b"SP"],
        "wrong_version": [craft(setpoint_body(q + 0.1), version=3)],
        "oversized": [craft(b"\xc4\xff\x04" + bytes(1300))],
        "nan": [craft(setpoint_body(nan_q), seq=2)],
        "out_of_range": [craft(setpoint_body(far_q), seq=3)],
        "bad_body": [craft(msgpack.packb({"p": 1, "q": b"12"}), seq=4)],
        "unsigned": [craft(setpoint_body(q + 0.1), key=None, flags=0)],
        "bad_signature": [craft(setpoint_body(q + 0.1), key=bytes(32)), craft(setpoint_body(q + 0.1), sig=b"12345678")],
        "duplicate": [captured],  # replayed as captured
        "stale": [old],  # an older capture, replayed late
    }
    randoms = [rng.integers(0, 256, rng.integers(1, 1500)).astype(np.uint8).tobytes() for _ in range(50)]
    for datagrams in bad.values():
        for d in datagrams:
            raw.sendto(d, server.address)
    for d in randoms:
        raw.sendto(d, server.address)
    time.sleep(0.3)
    counts = server.verifier.counters
    for reason, datagrams in bad.items():
        assert counts[reason] >= len(datagrams), reason
    assert sum(counts[r] for r in ("malformed", "oversized", "wrong_version", "unsigned")) >= len(randoms) + 6
    assert bus.led_writes(since=t0) == [] and off_registers(bus) == before
    assert station.link_ok and station.status()["rx"]["bad_signature"] == counts["bad_signature"]  # status reports it
    raw.close()
    station.close()


def test_the_station_reports_link_loss_and_raises_after_the_timeout(served):
    server, _ = served
    station = StationRobot(f"udp://127.0.0.1:{server.address[1]}", key=KEY, link_timeout_s=0.3)
    assert station.link_ok and station.status()["backend"] == ""
    station.sleep_until(station.now() + 0.1)
    server.stop()
    time.sleep(0.45)
    assert not station.link_ok
    with pytest.raises(BackendError, match="lost"):
        station.sleep_until(station.now() + 0.1)
    with pytest.raises(BackendError, match="lost"):
        station.scans()
    station.close()


def test_a_station_with_another_key_cannot_connect_and_is_told_why(served):
    server, bus = served
    n = len(bus.led_writes())
    with pytest.raises(BackendError, match="same key"):
        StationRobot(f"udp://127.0.0.1:{server.address[1]}", key=bytes(32), connect_timeout_s=0.5)
    assert server.verifier.counters["bad_signature"] >= 1 and len(bus.led_writes()) == n


def test_nan_targets_raise_at_the_station_and_nothing_is_sent(served):
    server, bus = served
    station = StationRobot(f"udp://127.0.0.1:{server.address[1]}", key=KEY)
    q = neutral_joints(DESC)
    q[1, 2] = np.inf
    with pytest.raises(JointTargetError):
        station.command_joints(q)
    time.sleep(0.1)
    assert server.commands_applied == 0 and server.verifier.counters["nan"] == 0 and len(bus.led_writes()) == 32
    station.close()


def test_a_station_with_another_robot_geometry_is_refused(served):
    server, _ = served
    other = replace(DESC, femur_m=DESC.femur_m + 0.01)
    with pytest.raises(BackendError, match="another robot description"):
        StationRobot(f"udp://127.0.0.1:{server.address[1]}", key=KEY, description=other)
    calibrated = DESC.with_trims(np.full((8, 3), 1.5))  # trims are the robot's own business
    StationRobot(f"udp://127.0.0.1:{server.address[1]}", key=KEY, description=calibrated).close()


def test_the_station_clock_follows_the_robot_clock(served):
    server, _ = served
    station = StationRobot(f"udp://127.0.0.1:{server.address[1]}", key=KEY)
    time.sleep(0.2)
    assert abs(station.now() - server.robot.now()) < 0.01  # same monotonic clock on loopback
    station.close()


class StallOnceRobot(RealRobot):
    """A real robot whose bus stalls once for ``stall_s`` (I2C clock stretching, a busy Pi)."""

    def __init__(self, *args, stall_s: float, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.stall_at, self.stall_s = self.now() + 0.3, stall_s

    def sleep_until(self, t: float) -> None:
        super().sleep_until(t)
        if self.stall_at is not None and self.now() >= self.stall_at:
            self.stall_at = None
            time.sleep(self.stall_s)


@pytest.mark.parametrize("periods", [1.5, 10.0])
def test_one_stall_is_one_overrun_as_the_loop_and_ros_rate_count_it(periods):
    """The server counts overruns as spider/runtime/loop.py and ROS's Rate.sleep do: the wait for a tick is
    reached after the tick is due (a stall of 1.5 periods counts; the old rule, more than 2 periods
    late, did not), and a long stall restarts the schedule instead of counting every missed tick."""
    period = 0.1  # 10 Hz: a loaded machine does not overrun a 100 ms tick by itself, so the count is exact
    robot = StallOnceRobot(DESC, i2c=FakeI2CBus(), lidar_port=None, ramp_stagger_s=0.0, hold_before_off_s=0.0,
                           stall_s=periods * period)
    server = LinkServer(robot, KEY, watchdog=PATIENT, rate_hz=1.0 / period)
    try:
        server.serve(duration_s=0.6 + periods * period)
    finally:
        server.close()
        robot.close()
    assert robot.stall_at is None  # the stall happened
    assert server.overruns == 1  # one stall, one overrun: not 0 (the old rule at 1.5 periods), not one per missed tick
