"""The servo layer: joint angle <-> servo angle <-> pulse width <-> PCA9685 12-bit ticks.

One code path for every backend (DESIGN.md "One robot description, one servo layer"): the real
backend writes these ticks to the PCA9685 boards, the sim turns the same quantised ticks back into
actuator targets, so a calibration, direction or quantisation bug shows up in the twin too.
Validation happens here, at the lowest layer: a non-finite or misshapen target raises
``JointTargetError`` before anything changes; out-of-limit targets are clamped and counted.

Chain per joint (arrays (8, 3)):
    q      -> clamp to [lower, upper]                                      joint angle [rad]
    servo  = range/2 + direction * deg(q - joint_at_mid) + trim            horn angle [deg]
    pulse  = pulse_min + servo / range * (pulse_max - pulse_min)           [us]
    ticks  = round(pulse * 1e-6 * f_pwm * 4096)                            12-bit counts
with f_pwm the frequency the PCA9685 really produces for its prescale (ref / 4096 / (prescale+1)).
"""

from __future__ import annotations

import numpy as np

from spider.robot.description import RobotDescription
from spider.errors import JointTargetError

TICKS_PER_PERIOD = 4096


def pca9685_prescale(reference_clock_hz: float, frequency_hz: float) -> int:
    """PRE_SCALE register value, computed as adafruit_pca9685 does."""
    prescale = int(reference_clock_hz / 4096.0 / frequency_hz + 0.5) - 1
    if prescale < 3:
        raise ValueError(f"PCA9685 cannot run at {frequency_hz} Hz with a {reference_clock_hz} Hz clock")
    return prescale


def pca9685_frequency(reference_clock_hz: float, frequency_hz: float) -> float:
    """The PWM frequency the chip really produces for a requested one [Hz]."""
    return reference_clock_hz / 4096.0 / (pca9685_prescale(reference_clock_hz, frequency_hz) + 1)


def validate_joint_targets(q: np.ndarray) -> np.ndarray:
    """Return ``q`` as a float (8, 3) array or raise JointTargetError naming the problem."""
    try:
        arr = np.array(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise JointTargetError(f"joint targets must be numeric, got {type(q).__name__}") from exc
    if arr.shape != (8, 3):
        raise JointTargetError(f"joint targets must have shape (8, 3), got {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        leg, joint = np.argwhere(bad)[0]
        raise JointTargetError(f"joint target for leg {leg} joint {joint} is {arr[leg, joint]}; nothing was sent")
    return arr


class ServoLayer:
    """Converts joint targets to PCA9685 ticks and back for one robot description."""

    def __init__(self, desc: RobotDescription):
        self.lower = desc.joint_lower_rad
        self.upper = desc.joint_upper_rad
        self.direction = desc.direction
        self.joint_at_mid = desc.joint_at_mid_rad
        self.trim_deg = desc.trim_deg
        self.range_deg = desc.actuation_range_deg
        self.pulse_min = desc.pulse_min_us
        self.pulse_max = desc.pulse_max_us
        freq = [pca9685_frequency(b.reference_clock_hz, desc.servo.pwm_frequency_hz) for b in desc.boards]
        self.frequency_hz = np.asarray(freq)[desc.board_index]  # (8, 3) real PWM frequency per joint
        self.clamp_events = 0  # joints clamped to their limits, summed over calls
        self.last_ticks: np.ndarray | None = None  # last accepted command

    # joint <-> servo horn angle ------------------------------------------------------------
    def joint_to_servo_deg(self, q: np.ndarray) -> np.ndarray:
        servo = self.range_deg / 2 + self.direction * np.rad2deg(q - self.joint_at_mid) + self.trim_deg
        return np.clip(servo, 0.0, self.range_deg)

    def servo_deg_to_joint(self, servo_deg: np.ndarray) -> np.ndarray:
        return self.joint_at_mid + np.deg2rad((servo_deg - self.trim_deg - self.range_deg / 2) * self.direction)

    # servo angle <-> pulse <-> ticks --------------------------------------------------------
    def servo_deg_to_ticks(self, servo_deg: np.ndarray) -> np.ndarray:
        pulse_us = self.pulse_min + servo_deg / self.range_deg * (self.pulse_max - self.pulse_min)
        return np.rint(pulse_us * 1e-6 * self.frequency_hz * TICKS_PER_PERIOD).astype(np.int64)

    def ticks_to_servo_deg(self, ticks: np.ndarray) -> np.ndarray:
        pulse_us = np.asarray(ticks, dtype=float) * 1e6 / (self.frequency_hz * TICKS_PER_PERIOD)
        return (pulse_us - self.pulse_min) / (self.pulse_max - self.pulse_min) * self.range_deg

    # the two directions a backend uses ------------------------------------------------------
    def clamp(self, q: np.ndarray) -> tuple[np.ndarray, int]:
        """Clamp joint targets to the limits; returns (clamped, number of joints clamped)."""
        clamped = np.clip(q, self.lower, self.upper)
        return clamped, int(np.count_nonzero(clamped != q))

    def joints_to_ticks(self, q: np.ndarray) -> np.ndarray:
        """Validated, clamped joint targets (8, 3) [rad] -> ticks (8, 3) int. Records the command."""
        arr = validate_joint_targets(q)
        arr, n = self.clamp(arr)
        ticks = self.servo_deg_to_ticks(self.joint_to_servo_deg(arr))
        self.clamp_events += n
        self.last_ticks = ticks
        return ticks

    def ticks_to_joints(self, ticks: np.ndarray) -> np.ndarray:
        """Ticks (8, 3) -> the joint angle the servo horn then holds [rad] (the sim's actuator target)."""
        return self.servo_deg_to_joint(self.ticks_to_servo_deg(ticks))

    def tick_resolution_rad(self) -> np.ndarray:
        """Joint angle of one tick (8, 3) [rad]: the quantisation step of every command."""
        us_per_tick = 1e6 / (self.frequency_hz * TICKS_PER_PERIOD)
        return np.deg2rad(us_per_tick / (self.pulse_max - self.pulse_min) * self.range_deg)
