"""The I2C bus factory: the only place that imports Blinka's ``board``/``busio``, lazily."""

from __future__ import annotations

import os
from typing import Any

from spider.errors import BackendError


def open_i2c_bus(frequency_hz: int = 400_000) -> Any:
    """Open the Raspberry Pi's I2C bus (SCL/SDA, GPIO 3/2) through Blinka.

    Args:
        frequency_hz: bus clock; 400 kHz writes 24 servo channels in about 3.5 ms (100 kHz: 13 ms).
            On Linux the kernel's setting (dtparam=i2c_arm_baudrate) wins; Blinka ignores it.
    Raises:
        BackendError naming what is missing (Blinka, platform support, /dev/i2c-1).
    """
    os.environ.setdefault("BLINKA_SKIP_DEPENDENCY_CHECK", "1")  # never prompt to install at import
    try:
        import board
        import busio
    except ImportError as exc:
        raise BackendError(
            f"the real backend needs Adafruit Blinka ('board', 'busio'): {exc}; "
            "install the 'real' extra (pip install -e .[real]) on the Raspberry Pi"
        ) from exc
    except NotImplementedError as exc:
        raise BackendError(f"Blinka does not recognise this board ({exc}); run the real backend on the Raspberry Pi") from exc
    try:
        return busio.I2C(board.SCL, board.SDA, frequency=frequency_hz)
    except (ImportError, AttributeError, NotImplementedError) as exc:
        raise BackendError(
            f"no I2C bus on this machine ({type(exc).__name__}: {exc}); the real backend runs on the "
            "Raspberry Pi with I2C enabled (raspi-config -> Interface Options -> I2C, /dev/i2c-1)"
        ) from exc
    except (OSError, ValueError) as exc:
        raise BackendError(f"cannot open the I2C bus: {exc}; is /dev/i2c-1 there and is the user in group 'i2c'?") from exc
