"""``python -m tests.fakes.real_backend_cli STATE.json ARGS...``: the ``spider`` CLI with the real backend on the fake PCA9685 bus.

For tests that signal a real-backend command in its own process. Blinka's ``board`` and ``busio``
modules are replaced by stand-ins whose ``busio.I2C`` is a ``spider_real.emulators.pca9685_bus.FakeI2CBus``
(spider_real/i2c_bus.py runs as on the Pi). Whenever a bus write changes what the 32 channels
output, their state goes to STATE.json ({"ADDR:CH": high ticks, or null for no pulses}), written
atomically, so the test reads what the chips last showed even after the process was killed.
"""

from __future__ import annotations

import json
import os
import sys
import types

from spider_real.emulators.pca9685_bus import FakeI2CBus


class MirroredBus(FakeI2CBus):
    """A fake bus that mirrors its channel outputs to a file after every change."""

    def __init__(self, path: str) -> None:
        super().__init__()
        self.path, self._last = path, None
        self._mirror()

    def writeto(self, address, buffer, *, start=0, end=None) -> None:
        super().writeto(address, buffer, start=start, end=end)
        self._mirror()

    def _mirror(self) -> None:
        state = {f"{a:#x}:{ch}": ticks for (a, ch), ticks in self.pulses().items()}
        if state != self._last:
            self._last = state
            tmp = f"{self.path}.tmp"
            with open(tmp, "w") as f:
                json.dump(state, f)
            os.replace(tmp, self.path)


def main() -> int:
    state_path, argv = sys.argv[1], sys.argv[2:]
    bus = MirroredBus(state_path)
    board, busio = types.ModuleType("board"), types.ModuleType("busio")  # Blinka stand-ins: the I2C bus is the fake
    board.SCL, board.SDA = "SCL", "SDA"
    busio.I2C = lambda scl, sda, frequency=400_000: bus
    busio.SPI = type("SPI", (), {})  # names adafruit_bus_device's type hints import
    busio.UART = type("UART", (), {})
    sys.modules["board"], sys.modules["busio"] = board, busio
    from spider.cli.main import main as spider_main

    return spider_main(argv)


if __name__ == "__main__":
    sys.exit(main())
