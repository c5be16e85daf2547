"""A fake I2C bus with PCA9685 chips behind it, modelled at register level for the real driver.

Models what adafruit_pca9685 relies on (NXP PCA9685 datasheet, section 7): a register pointer set
by the first byte of every write; MODE1 auto-increment (AI, bit 5) deciding whether the pointer
advances; SLEEP (bit 4) gating the oscillator and the PRE_SCALE write; RESTART (bit 7) cleared by
writing 1; LEDn_ON/OFF with the full-on / full-off bit 4 of the high bytes; ALL_LED registers;
power-on values (MODE1 = 0x11, every LED full-off, PRE_SCALE = 0x1E). Every transaction is logged
with a monotonic timestamp so tests can check what reached the chips and when.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

MODE1, PRE_SCALE, LED0, ALL_LED = 0x00, 0xFE, 0x06, 0xFA
AI, SLEEP, RESTART = 0x20, 0x10, 0x80
FULL = 0x10  # bit 4 of LEDn_ON_H / LEDn_OFF_H


@dataclass
class FakePCA9685:
    """Register memory of one chip."""

    regs: bytearray = field(default_factory=lambda: bytearray(256))

    def __post_init__(self) -> None:
        self.regs[MODE1] = 0x11
        self.regs[PRE_SCALE] = 0x1E
        for ch in range(16):
            self.regs[LED0 + 4 * ch + 3] = FULL  # LEDn_OFF_H: full off at power-on
        self.regs[ALL_LED + 3] = FULL

    def write(self, reg: int, data: bytes) -> None:
        for byte in data:
            self._write_reg(reg, byte)
            if self.regs[MODE1] & AI:
                reg = (reg + 1) & 0xFF
                if reg == 0:
                    break

    def read(self, reg: int, n: int) -> bytes:
        out = bytearray()
        for _ in range(n):
            out.append(self.regs[reg])
            if self.regs[MODE1] & AI:
                reg = (reg + 1) & 0xFF
        return bytes(out)

    def _write_reg(self, reg: int, value: int) -> None:
        if reg == MODE1:
            self.regs[MODE1] = value & ~RESTART & 0xFF  # writing 1 to RESTART clears it
        elif reg == PRE_SCALE:
            if self.regs[MODE1] & SLEEP:  # blocked while the oscillator runs
                self.regs[PRE_SCALE] = max(value, 3)
        elif ALL_LED <= reg < ALL_LED + 4:
            self.regs[reg] = value
            for ch in range(16):
                self.regs[LED0 + 4 * ch + reg - ALL_LED] = value
        else:
            self.regs[reg] = value

    # what the outputs do ------------------------------------------------------------------
    def on_off(self, channel: int) -> tuple[int, int]:
        """(ON, OFF) registers of a channel, 13 bits each (bit 12 = full on / full off)."""
        r = self.regs[LED0 + 4 * channel : LED0 + 4 * channel + 4]
        return r[0] | r[1] << 8, r[2] | r[3] << 8

    def pulse_ticks(self, channel: int) -> int | None:
        """High time of a channel in ticks per period; None when no pulses (full off or asleep)."""
        on, off = self.on_off(channel)
        if self.regs[MODE1] & SLEEP or off & 0x1000:
            return None
        if on & 0x1000:
            return 4096
        return ((off & 0xFFF) - (on & 0xFFF)) % 4096

    def frequency_hz(self, reference_clock_hz: float = 25e6) -> float:
        return reference_clock_hz / 4096 / (self.regs[PRE_SCALE] + 1)


@dataclass(frozen=True)
class Transaction:
    t: float  # time.monotonic() [s]
    address: int
    kind: str  # "write" | "read" | "probe"
    register: int | None
    data: bytes


class FakeI2CBus:
    """Quacks like busio.I2C for adafruit_bus_device: lock, writeto, writeto_then_readfrom."""

    def __init__(self, addresses: tuple[int, ...] = (0x40, 0x41)):
        self.chips = {a: FakePCA9685() for a in addresses}
        self.log: list[Transaction] = []
        self._lock = threading.Lock()
        self._locked = False

    def try_lock(self) -> bool:
        if self._locked:
            return False
        self._locked = True
        return True

    def unlock(self) -> None:
        self._locked = False

    def scan(self) -> list[int]:
        return sorted(self.chips)

    def _chip(self, address: int) -> FakePCA9685:
        if address not in self.chips:
            raise OSError(121, "Remote I/O error")  # what Linux i2c-dev reports for a NACK
        return self.chips[address]

    def writeto(self, address: int, buffer, *, start: int = 0, end: int | None = None) -> None:
        data = bytes(buffer[start:end])
        chip = self._chip(address)
        with self._lock:
            if not data:
                self.log.append(Transaction(time.monotonic(), address, "probe", None, b""))
                return
            chip.write(data[0], data[1:])
            self.log.append(Transaction(time.monotonic(), address, "write", data[0], data[1:]))

    def readfrom_into(self, address: int, buffer, *, start: int = 0, end: int | None = None) -> None:
        chip = self._chip(address)
        n = (len(buffer) if end is None else end) - start
        buffer[start : start + n] = chip.read(0, n)

    def writeto_then_readfrom(self, address, buffer_out, buffer_in, *, out_start=0, out_end=None, in_start=0, in_end=None, **_kw) -> None:
        out = bytes(buffer_out[out_start:out_end])  # copy first: the driver reuses one buffer for both
        chip = self._chip(address)
        n = (len(buffer_in) if in_end is None else in_end) - in_start
        with self._lock:
            data = chip.read(out[0], n)
            buffer_in[in_start : in_start + n] = data
            self.log.append(Transaction(time.monotonic(), address, "read", out[0], data))

    # helpers for tests ----------------------------------------------------------------------
    def led_writes(self, since: float = 0.0) -> list[Transaction]:
        """Writes that touched LED registers after ``since`` [monotonic s]."""
        return [tr for tr in self.log if tr.kind == "write" and LED0 <= tr.register < ALL_LED + 4 and tr.t >= since]

    def pulses(self) -> dict[tuple[int, int], int | None]:
        """(address, channel) -> high ticks or None, for all 32 channels."""
        return {(a, ch): chip.pulse_ticks(ch) for a, chip in self.chips.items() for ch in range(16)}
