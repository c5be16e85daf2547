"""`spider calibrate` on the register-level fake I2C bus: moves, trims, write-back, power off."""

import shutil

import numpy as np
import pytest

from spider.cli.main import main
from spider.cli.calibrate import calibrate_session
from spider.robot.description import load_description, neutral_joints
from spider.paths import DEFAULT_DESCRIPTION
from spider.robot.servo import ServoLayer
from spider_real.calibration import Calibrator
from spider_real.robot import RealRobot
from spider_real.emulators.pca9685_bus import FakeI2CBus

PERIOD_US = 1e6 / (25e6 / 4096 / 122)  # 50.03 Hz at prescale 121


def ticks_for_servo_deg(deg):
    return round((500 + deg / 180 * 2000) / PERIOD_US * 4096)


@pytest.fixture
def yaml_copy(tmp_path):
    path = tmp_path / "spider.yaml"
    shutil.copy(DEFAULT_DESCRIPTION, path)
    return path


def session(path, keys, bus):
    lines = []
    trims = calibrate_session(str(path), iter(keys), i2c=bus, stagger_s=0.0, echo=lines.append)
    return trims, lines


def test_nudged_trims_are_written_back_into_the_description(yaml_copy):
    trims, lines = session(yaml_copy, "m++++n--w q", FakeI2CBus())
    expect = np.zeros((8, 3))
    expect[0, 0], expect[0, 1] = 2.0, -1.0
    np.testing.assert_array_equal(trims, expect)
    desc = load_description(yaml_copy)
    np.testing.assert_array_equal(desc.trim_deg, expect)
    original = DEFAULT_DESCRIPTION.read_text().splitlines()
    changed = [a for a, b in zip(original, yaml_copy.read_text().splitlines()) if a != b]
    assert len(changed) == 1  # only the L1 row of calibration.trim_deg
    assert any("written" in line for line in lines)


def test_mid_min_max_and_calibrated_move_only_the_servo_under_calibration(yaml_copy):
    bus = FakeI2CBus()
    chip = bus.chips[0x41]  # R1 femur: board 0x41 channel 1, mirrored
    desc = load_description(yaml_copy)
    robot = RealRobot(desc, i2c=bus, lidar_port=None)
    cal = Calibrator(desc, robot.output, echo=lambda s: None)
    cal.move()
    for _ in range(13):  # L1 coxa, femur, tibia, L2 ..., R1 coxa, R1 femur
        cal.press("n")
    assert cal.describe().startswith("R1 femur (board 0x41 channel 1)")
    others = {(a, ch): c.on_off(ch)[1] for a, c in bus.chips.items() for ch in range(12) if (a, ch) != (0x41, 1)}
    results = {}
    for key in "mlhc":
        cal.press(key)
        results[key] = chip.on_off(1)[1]
    assert results["m"] == ticks_for_servo_deg(90) == 307
    assert results["l"] == ticks_for_servo_deg(90 + 70)  # femur lower limit -70 deg, direction -1
    assert results["h"] == ticks_for_servo_deg(90 - 85)  # upper limit +85 deg
    assert results["c"] == ServoLayer(desc).joints_to_ticks(neutral_joints(desc))[4, 1]
    cal.press("+")
    assert chip.on_off(1)[1] == ServoLayer(desc.with_trims(cal.trims)).joints_to_ticks(cal.target())[4, 1]
    assert {(a, ch): c.on_off(ch)[1] for a, c in bus.chips.items() for ch in range(12) if (a, ch) != (0x41, 1)} == others
    assert all(v == 307 for v in others.values())  # every other servo holds mid
    robot.close()


def test_a_trim_shifts_mid_by_the_trim_in_servo_degrees(yaml_copy):
    bus = FakeI2CBus()
    session(yaml_copy, "]]", bus)  # +5 deg on L1 coxa, not written
    np.testing.assert_array_equal(load_description(yaml_copy).trim_deg, np.zeros((8, 3)))
    log = [w for w in bus.led_writes() if w.address == 0x40 and w.register == 6 and not w.data[3] & 0x10]
    assert [int.from_bytes(w.data[2:4], "little") for w in log] == [307, ticks_for_servo_deg(92.5), ticks_for_servo_deg(95)]


def test_the_session_ends_with_every_output_off(yaml_copy):
    bus = FakeI2CBus()
    session(yaml_copy, "mlhcq", bus)
    assert all(p is None for p in bus.pulses().values())


def test_calibrate_on_a_pc_without_i2c_fails_with_a_clear_message(capsys, yaml_copy):
    assert main(["calibrate", "--description", str(yaml_copy), "--keys", "q"]) == 2
    assert "Raspberry Pi" in capsys.readouterr().err
