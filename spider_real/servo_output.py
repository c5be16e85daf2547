"""Servo output: the servo layer's ticks onto two PCA9685 boards through adafruit_pca9685.

The real backend writes ``duty_cycle = ticks << 4``: the driver shifts it back by four, so the
chip's OFF register holds exactly the servo layer's ticks (ON = 0), the very ticks the sim uses.
Only channels whose ticks changed are written (one 5-byte I2C write each). Off = the full-off bit
on every channel (no pulses: the servos go limp); the chip keeps pulsing after the process dies,
so power-off must be written, never left to ``deinit()``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from spider.robot.description import RobotDescription
from spider.errors import BackendError
from spider.robot.servo import pca9685_prescale

CHANNELS_PER_BOARD = 16


class ServoOutput:
    """The 24 joints' PWM channels on the description's boards."""

    def __init__(self, desc: RobotDescription, i2c: Any):
        self.desc = desc
        self.i2c = i2c
        self.boards: list[Any] = []  # adafruit_pca9685.PCA9685, in servo_boards order
        self.written = np.full((8, 3), -1, dtype=np.int64)  # ticks on each joint's channel, -1 = off
        self.channel_writes = 0  # I2C channel writes since configure

    def configure(self) -> None:
        """Probe every board, set the PWM frequency, switch every output off."""
        try:
            from adafruit_pca9685 import PCA9685
        except ImportError as exc:
            raise BackendError(f"the real backend needs adafruit-circuitpython-pca9685 ({exc}): pip install -e .[real]") from exc

        self.boards = []
        for i, board in enumerate(self.desc.boards):
            try:
                pca = PCA9685(self.i2c, address=board.address, reference_clock_speed=int(round(board.reference_clock_hz)))
            except (ValueError, OSError) as exc:
                found = ", ".join(f"0x{a:02x}" for a in _scan(self.i2c)) or "none"
                raise BackendError(
                    f"no PCA9685 at I2C address 0x{board.address:02x} (servo_boards[{i}] in the robot description); "
                    f"devices found: {found}. Check the board's power, wiring and address jumpers ({exc})"
                ) from exc
            pca.frequency = self.desc.servo.pwm_frequency_hz
            want = pca9685_prescale(board.reference_clock_hz, self.desc.servo.pwm_frequency_hz)
            if pca.prescale_reg != want:
                raise BackendError(f"PCA9685 0x{board.address:02x}: PRE_SCALE reads {pca.prescale_reg}, wrote {want}")
            self.boards.append(pca)
        self.all_off()

    def _channel(self, leg: int, joint: int) -> Any:
        return self.boards[self.desc.board_index[leg, joint]].channels[int(self.desc.channel[leg, joint])]

    def write_ticks(self, ticks: np.ndarray, mask: np.ndarray | None = None) -> int:
        """Write ticks (8, 3) to the joints' channels that changed (and are in ``mask``); returns writes."""
        ticks = np.asarray(ticks, dtype=np.int64)
        if np.any((ticks < 1) | (ticks > 4095)):
            raise ValueError(f"PCA9685 ticks must be 1..4095, got {ticks.min()}..{ticks.max()}")
        change = ticks != self.written
        if mask is not None:
            change &= mask
        for leg, joint in np.argwhere(change):
            self._channel(leg, joint).duty_cycle = int(ticks[leg, joint]) << 4
            self.written[leg, joint] = ticks[leg, joint]
        n = int(np.count_nonzero(change))
        self.channel_writes += n
        return n

    def off(self, mask: np.ndarray) -> None:
        """Full-off on the joints in ``mask`` (8, 3) bool."""
        for leg, joint in np.argwhere(mask):
            self._channel(leg, joint).duty_cycle = 0  # < 0x10: the driver sets the full-off bit
            self.written[leg, joint] = -1
            self.channel_writes += 1

    def all_off(self) -> None:
        """Full-off on every channel of every board (16 per board, used by a servo or not)."""
        for pca in self.boards:
            for ch in range(CHANNELS_PER_BOARD):
                pca.channels[ch].duty_cycle = 0
        self.written[:] = -1
        self.channel_writes += CHANNELS_PER_BOARD * len(self.boards)

    @property
    def powered(self) -> np.ndarray:
        """(8, 3) bool: joints whose channel is pulsing."""
        return self.written >= 0


def _scan(i2c: Any) -> list[int]:
    try:
        return list(i2c.scan())
    except Exception:  # a bus without scan(): the message just lists nothing
        return []
