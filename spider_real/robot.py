"""The real robot: two PCA9685 boards and an RPLidar behind the spider.robot.hal.Robot contract.

Lifecycle as ros2_control's hardware components: unconfigured -> ``configure()`` (bus up, both
boards probed, 50 Hz set, every output off, lidar started) -> inactive -> ``activate()`` (servo
power on, leg by leg to the neutral standing pose: hobby servos have no feedback, the first pulse
snaps the joint, so the legs come up one at a time from a known pose) -> activating -> active ->
``deactivate()`` (hold, then full-off on every channel) -> inactive; ``close()`` finalizes. The
constructor configures; ``set_servo_power(True/False)`` activates / deactivates. Power goes off
on ``close()``, at interpreter exit, on SIGINT/SIGTERM (see spider.robot.lifecycle) and when a bus
write fails. The clock is ``time.monotonic()``.
"""

from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np

from spider.robot.description import RobotDescription, load_description, neutral_joints
from spider.errors import BackendError, ConfigError
from spider.robot.hal import LidarModeInfo, LidarScan
from spider.robot.servo import ServoLayer
from spider_real.i2c_bus import open_i2c_bus
from spider_real.lidar_input import LidarInput
from spider_real.servo_output import ServoOutput

LEG_ORDER = (0, 4, 1, 5, 2, 6, 3, 7)  # power-on order: front pair first, alternating sides


class RealRobot:
    """The spider on its own hardware. Options are keyword arguments (``open_robot("real", ...)``).

    Args:
        description: robot description (default models/spider.yaml).
        i2c: an open I2C bus (tests inject spider_real.emulators.FakeI2CBus); default: Blinka's, lazily.
        i2c_frequency_hz: bus clock when this class opens the bus.
        lidar_port: serial port of the RPLidar, or None to run without a lidar.
        serial_factory: ``factory(port, baudrate, timeout=)`` -> serial port (tests: a pty).
        lidar_timeout_s: serial read timeout; a stall is detected after this long.
        ramp_stagger_s: pause between legs when powering on.
        hold_before_off_s: how long deactivate holds the last pulses before switching off.
    """

    def __init__(self, description: RobotDescription | None = None, *, i2c: Any = None, i2c_frequency_hz: int = 400_000,
                 lidar_port: str | None = "/dev/ttyUSB0", serial_factory: Callable[..., Any] | None = None,
                 lidar_timeout_s: float = 1.0, ramp_stagger_s: float = 0.15, hold_before_off_s: float = 0.2,
                 configure: bool = True):
        self.description = description if description is not None else load_description()
        if self.description.faults:  # refused before any bus is opened
            where = f" ({self.description.source})" if self.description.source else ""
            raise ConfigError(f"faults describe a twin's robot; the real backend takes a description without a faults: section{where}")
        self.layer = ServoLayer(self.description)
        self.neutral = neutral_joints(self.description)
        self._i2c, self._i2c_frequency_hz = i2c, i2c_frequency_hz
        self.lidar_port, self.serial_factory, self.lidar_timeout_s = lidar_port, serial_factory, lidar_timeout_s
        self.ramp_stagger_s, self.hold_before_off_s = ramp_stagger_s, hold_before_off_s
        self.state = "unconfigured"  # -> inactive -> active -> inactive ... -> finalized
        self.output: ServoOutput | None = None
        self.lidar: LidarInput | None = None
        self.target_ticks: np.ndarray | None = None  # last accepted command (8, 3)
        if configure:
            self.configure()

    # lifecycle ---------------------------------------------------------------------------
    def configure(self) -> None:
        """Bus up, both boards probed and set to the PWM frequency, every output off, lidar on."""
        if self.state != "unconfigured":
            return
        if self._i2c is None:
            self._i2c = open_i2c_bus(self._i2c_frequency_hz)
        self.output = ServoOutput(self.description, self._i2c)
        self.output.configure()
        if self.lidar_port is not None:
            spec = self.description.lidar
            self.lidar = LidarInput(self.lidar_port, serial_factory=self.serial_factory, timeout_s=self.lidar_timeout_s,
                                    nominal_rate_hz=spec.rate_hz, nominal_samples_per_rev=spec.samples_per_rev)
            try:
                self.lidar.start()
            except BackendError:
                self.output.all_off()
                raise
        self.state = "inactive"

    def activate(self, wait: bool = False) -> None:
        """Servo power on: leg by leg to the neutral standing pose, ``ramp_stagger_s`` apart.

        The ramp runs on while the caller keeps calling the contract (``sleep_until``,
        ``command_joints``, ``scans``), so a 50 Hz loop or the link server never blocks on it;
        ``wait=True`` blocks until it is done. Commands during the ramp are kept and written once
        every leg is up (state ``activating`` -> ``active``).
        """
        if self.state in ("active", "activating"):
            return
        self._require("inactive", "activate")
        self._ramp_legs, self._ramp_next_t = 0, time.monotonic()
        self._ramp_ticks = self.layer.joints_to_ticks(self.neutral)
        self._commanded_during_ramp = False
        self.state = "activating"
        self._advance_ramp()
        while wait and self.state == "activating":
            time.sleep(0.005)
            self._advance_ramp()

    def _advance_ramp(self) -> None:
        if self.state != "activating":
            return
        now = time.monotonic()
        if self.ramp_stagger_s <= 0:
            self._ramp_legs = len(LEG_ORDER)
        elif now >= self._ramp_next_t:  # one more leg, never two at once (inrush current)
            self._ramp_legs += 1
            self._ramp_next_t = now + self.ramp_stagger_s
        n_legs = self._ramp_legs
        legs = np.zeros((8, 3), dtype=bool)
        legs[list(LEG_ORDER[:n_legs])] = True
        try:
            self.output.write_ticks(self._ramp_ticks, mask=legs)  # writes only the legs just added
            if n_legs == len(LEG_ORDER):
                self.state = "active"
                if self._commanded_during_ramp:
                    self.output.write_ticks(self.target_ticks)
                else:
                    self.target_ticks = self._ramp_ticks
        except OSError as exc:
            self._emergency_off()
            self.state = "inactive"
            raise BackendError(f"I2C write failed while powering on: {exc}") from exc

    def deactivate(self) -> None:
        """Hold the last pulses for a moment, then full-off on every channel."""
        if self.state not in ("active", "activating"):
            return
        if self.state == "active" and self.hold_before_off_s > 0:
            time.sleep(self.hold_before_off_s)
        self._emergency_off()
        self.state = "inactive"

    def _require(self, state: str, action: str) -> None:
        if self.state != state:
            raise BackendError(f"cannot {action} the real robot in state '{self.state}' (needs '{state}')")

    def _emergency_off(self) -> None:
        try:
            self.output.all_off()
        except OSError:
            pass  # the bus is gone: nothing more can be written

    # the contract ------------------------------------------------------------------------
    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        while self.state == "activating" and time.monotonic() < t:  # step the power-on ramp meanwhile
            self._advance_ramp()
            time.sleep(max(0.0, min(0.005, t - time.monotonic())))
        dt = t - time.monotonic()
        if dt > 0:
            time.sleep(dt)

    def set_servo_power(self, on: bool) -> None:
        self.activate() if on else self.deactivate()

    def command_joints(self, q: np.ndarray) -> None:
        """Validate and clamp (servo layer), then write the changed channels if powered."""
        ticks = self.layer.joints_to_ticks(q)  # raises JointTargetError before anything moves
        self.target_ticks = ticks
        if self.state == "activating":
            self._commanded_during_ramp = True
            self._advance_ramp()
            return
        if self.state != "active":
            return  # unpowered servos get no pulses; activate() starts from the neutral pose
        try:
            self.output.write_ticks(ticks)
        except OSError as exc:
            self._emergency_off()
            raise BackendError(f"I2C write failed, servos switched off: {exc}") from exc

    def scans(self) -> list[LidarScan]:
        self._advance_ramp()
        return self.lidar.scans() if self.lidar is not None else []

    def set_lidar_mode(self, rate_hz: float | None, sector: tuple[float, float] | None) -> LidarModeInfo:
        """Lidar rate (motor PWM: RPLidar A2/A3 only; ConfigError on an A1) and sector (cut in software).

        See spider.robot.hal.LidarModeControl and spider_real.lidar_input.LidarInput.set_mode.
        """
        if self.lidar is None:
            raise ConfigError("lidar mode: the real robot was opened without a lidar (--no-lidar / lidar_port=None)")
        return self.lidar.set_mode(rate_hz, sector)

    def lidar_mode(self) -> LidarModeInfo:
        if self.lidar is None:
            return LidarModeInfo(0.0, None, 0, False, "no lidar (opened with --no-lidar)")
        return self.lidar.mode()

    def close(self) -> None:
        """Power off, stop the lidar, release the bus. Safe to call twice."""
        if self.state == "finalized":
            return
        if self.output is not None and self.output.boards:
            self._emergency_off()
        if self.lidar is not None:
            self.lidar.stop()
        self.state = "finalized"

    def status(self) -> dict:
        """Lifecycle state, servo power and counters, for the link's status messages."""
        return {
            "state": self.state,
            "power": self.state in ("active", "activating"),
            "channel_writes": self.output.channel_writes if self.output else 0,
            "clamp_events": self.layer.clamp_events,
            "lidar_recoveries": dict(self.lidar.recoveries) if self.lidar else {},
            "scans_dropped": self.lidar.scans_dropped if self.lidar else 0,
            "lidar_rejected": dict(self.lidar.rejected) if self.lidar else {},
            "lidar_mode": self.lidar_mode().as_dict(),
        }

    def __enter__(self) -> "RealRobot":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
