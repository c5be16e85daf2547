"""The real backend's servo output, driving the real adafruit_pca9685 against a register-level fake bus."""

import os
import signal
import time
from dataclasses import replace

import numpy as np
import pytest

from spider.robot.description import ServoBoard, load_description, neutral_joints
from spider.errors import BackendError, JointTargetError
from spider.robot.servo import ServoLayer
from spider.session.backends import open_robot
from spider_real.i2c_bus import open_i2c_bus
from spider.robot.lifecycle import powered_down_on_exit
from spider_real.robot import LEG_ORDER, RealRobot
from spider_real.emulators.pca9685_bus import FakeI2CBus

DESC = load_description()


def make_robot(bus=None, **kw):
    return RealRobot(DESC, i2c=bus or FakeI2CBus(), lidar_port=None, ramp_stagger_s=0.0, hold_before_off_s=0.0, **kw)


def test_the_fake_chip_models_auto_increment_and_a_sleep_gated_prescale():
    bus = FakeI2CBus(addresses=(0x40,))
    chip = bus.chips[0x40]
    bus.writeto(0x40, bytes([0x00, 0x00]))  # MODE1: awake, auto-increment off
    bus.writeto(0x40, bytes([0xFE, 50]))
    assert chip.regs[0xFE] == 0x1E  # PRE_SCALE ignored while the oscillator runs
    bus.writeto(0x40, bytes([0x06, 1, 2, 3, 4]))
    assert list(chip.regs[6:10]) == [4, 0, 0, 0x10]  # without AI every byte lands in LED0_ON_L
    bus.writeto(0x40, bytes([0x00, 0x10]))  # sleep
    bus.writeto(0x40, bytes([0xFE, 50]))
    assert chip.regs[0xFE] == 50
    bus.writeto(0x40, bytes([0x00, 0xA0]))  # restart + auto-increment: RESTART reads back cleared
    assert chip.regs[0x00] == 0x20
    bus.writeto(0x40, bytes([0x06, 0, 0, 0x33, 0x01]))
    assert chip.on_off(0) == (0, 0x133) and chip.pulse_ticks(0) == 0x133
    with pytest.raises(OSError):
        bus.writeto(0x41, b"")


def test_configure_sets_50hz_auto_increment_and_all_outputs_off():
    bus = FakeI2CBus()
    make_robot(bus)
    for chip in bus.chips.values():
        assert chip.regs[0xFE] == 121  # round(25 MHz / 4096 / 50) - 1
        assert chip.regs[0x00] & 0x20 and not chip.regs[0x00] & 0x10  # auto-increment on, awake
        assert abs(chip.frequency_hz() - 50.0) < 0.05
    assert all(p is None for p in bus.pulses().values())


def test_known_joint_angles_give_exact_off_ticks_on_the_right_boards_and_channels():
    bus = FakeI2CBus()
    robot = make_robot(bus)
    robot.set_servo_power(True)
    q = DESC.joint_at_mid_rad.copy()  # every servo at mid: 1500 us
    q[0, 0] += np.deg2rad(45)  # L1 coxa: servo 135 deg -> 2000 us
    q[4, 1] += np.deg2rad(30)  # R1 femur, mirrored (direction -1): servo 60 deg -> 1166.7 us
    q[7, 2] -= np.deg2rad(20)  # R4 tibia, mirrored: servo 110 deg -> 1722.2 us
    robot.command_joints(q)
    period_us = 1e6 / (25e6 / 4096 / 122)  # the chip's real period at prescale 121
    expect = {(0x40, ch): round(1500 / period_us * 4096) for ch in range(12)}
    expect.update({(0x41, ch): round(1500 / period_us * 4096) for ch in range(12)})
    expect[(0x40, 0)] = round(2000 / period_us * 4096)
    expect[(0x41, 1)] = round((500 + 60 / 180 * 2000) / period_us * 4096)
    expect[(0x41, 11)] = round((500 + 110 / 180 * 2000) / period_us * 4096)
    assert (expect[(0x40, 0)], expect[(0x41, 1)], expect[(0x41, 11)]) == (410, 239, 353)
    for (addr, ch), ticks in expect.items():
        on, off = bus.chips[addr].on_off(ch)
        assert (on, off) == (0, ticks), (hex(addr), ch)
    for addr in (0x40, 0x41):  # unused channels 12-15 never pulse
        assert [bus.chips[addr].pulse_ticks(ch) for ch in range(12, 16)] == [None] * 4
    np.testing.assert_array_equal(ServoLayer(DESC).joints_to_ticks(q), robot.output.written)  # the sim's ticks


def test_only_changed_channels_are_rewritten():
    bus = FakeI2CBus()
    robot = make_robot(bus)
    robot.set_servo_power(True)
    q = neutral_joints(DESC)
    robot.command_joints(q)
    t = bus.log[-1].t
    robot.command_joints(q)
    assert bus.led_writes(since=t + 1e-9) == []
    q2 = q.copy()
    q2[5, 2] += 0.05  # R2 tibia: board 0x41 channel 5
    robot.command_joints(q2)
    writes = bus.led_writes(since=t + 1e-9)
    assert [(w.address, w.register, len(w.data)) for w in writes] == [(0x41, 0x06 + 4 * 5, 4)]


def test_power_off_writes_full_off_on_all_32_channels():
    bus = FakeI2CBus()
    robot = make_robot(bus)
    robot.set_servo_power(True)
    assert sum(p is not None for p in bus.pulses().values()) == 24
    t = bus.log[-1].t
    robot.set_servo_power(False)
    writes = bus.led_writes(since=t + 1e-9)
    assert sorted((w.address, (w.register - 6) // 4) for w in writes) == sorted((a, ch) for a in (0x40, 0x41) for ch in range(16))
    for addr, chip in bus.chips.items():
        for ch in range(16):
            assert chip.on_off(ch)[1] & 0x1000, (hex(addr), ch)  # the full-off bit
    assert all(p is None for p in bus.pulses().values())


def test_commands_while_unpowered_reach_no_servo_and_nan_reaches_nothing():
    bus = FakeI2CBus()
    robot = make_robot(bus)
    n = len(bus.led_writes())
    robot.command_joints(neutral_joints(DESC))
    assert len(bus.led_writes()) == n
    robot.set_servo_power(True)
    n = len(bus.led_writes())
    q = neutral_joints(DESC)
    q[2, 1] = np.nan
    with pytest.raises(JointTargetError):
        robot.command_joints(q)
    assert len(bus.led_writes()) == n


def test_power_on_ramps_leg_by_leg_to_the_neutral_pose_without_blocking():
    bus = FakeI2CBus()
    robot = RealRobot(DESC, i2c=bus, lidar_port=None, ramp_stagger_s=0.03)
    t = bus.log[-1].t
    robot.set_servo_power(True)
    assert robot.state == "activating" and sum(p is not None for p in bus.pulses().values()) == 3  # first leg only
    q = neutral_joints(DESC)
    q[7, 0] += 0.1
    robot.command_joints(q)  # kept until every leg is up
    robot.sleep_until(robot.now() + 0.3)  # the ramp advances while the loop sleeps
    assert robot.state == "active"
    writes = bus.led_writes(since=t + 1e-9)
    legs = [_leg_of(w.address, (w.register - 6) // 4) for w in writes]
    assert [legs[i] for i in range(0, 24, 3)] == list(LEG_ORDER)
    starts = [writes[i].t for i in range(0, 24, 3)]
    assert min(np.diff(starts)) > 0.025
    assert [legs[i] for i in range(24, len(legs))] == [7]  # then the command, on the only channel it changes
    np.testing.assert_array_equal(robot.output.written, ServoLayer(DESC).joints_to_ticks(q))


def _leg_of(address: int, channel: int) -> int:
    board = [b.address for b in DESC.boards].index(address)
    hit = np.argwhere((DESC.board_index == board) & (DESC.channel == channel))
    return int(hit[0, 0])


def test_absent_board_gives_a_clear_error_at_configure():
    with pytest.raises(BackendError, match=r"no PCA9685 at I2C address 0x41.*found: 0x40"):
        make_robot(FakeI2CBus(addresses=(0x40,)))


def test_reference_clock_from_the_description_sets_prescale_and_ticks():
    boards = (ServoBoard(0x40, 26_600_000.0), ServoBoard(0x41, 25_000_000.0))
    desc = replace(DESC, boards=boards)
    bus = FakeI2CBus()
    robot = RealRobot(desc, i2c=bus, lidar_port=None, ramp_stagger_s=0.0)
    assert bus.chips[0x40].regs[0xFE] == round(26.6e6 / 4096 / 50) - 1 == 129
    robot.set_servo_power(True)
    np.testing.assert_array_equal(robot.output.written, ServoLayer(desc).joints_to_ticks(neutral_joints(desc)))
    q = DESC.joint_at_mid_rad.copy()
    q[:, 0] += np.deg2rad(45)  # every coxa at 2000 us
    robot.command_joints(q)
    assert (bus.chips[0x40].on_off(0)[1], bus.chips[0x41].on_off(0)[1]) == (409, 410)  # same pulse, two clocks


def test_close_powers_off_and_is_idempotent():
    bus = FakeI2CBus()
    robot = make_robot(bus)
    robot.set_servo_power(True)
    robot.close()
    robot.close()
    assert all(p is None for p in bus.pulses().values())


def test_opening_the_i2c_bus_on_a_pc_names_what_is_missing():
    with pytest.raises(BackendError, match="Raspberry Pi"):
        open_i2c_bus()
    with pytest.raises(BackendError, match="Raspberry Pi"):
        open_robot("real", lidar_port=None)


def test_sigterm_inside_the_lifecycle_guard_powers_every_channel_off():
    bus = FakeI2CBus()
    robot = make_robot(bus)
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(SystemExit) as exit_info:
        with powered_down_on_exit(robot):
            robot.set_servo_power(True)
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)  # the handler raises here
    assert exit_info.value.code == 128 + signal.SIGTERM
    assert all(p is None for p in bus.pulses().values()) and robot.state == "finalized"
    assert signal.getsignal(signal.SIGTERM) == before  # the previous handler is back


def test_an_unhandled_error_inside_the_lifecycle_guard_powers_off():
    bus = FakeI2CBus()
    robot = make_robot(bus)
    with pytest.raises(ZeroDivisionError):
        with powered_down_on_exit(robot):
            robot.set_servo_power(True)
            1 / 0
    assert all(p is None for p in bus.pulses().values())
