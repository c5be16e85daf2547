"""Servo calibration, one servo at a time: move to mid / min / max / calibrated, nudge the trim.

As the original robot's Servo class (rotate_to_midle / rotate_to_min / rotate_to_max /
rotate_to_calibrated): here mid is the servo's mid range (the joint at ``joint_at_mid``; the trim is
right when the segment then sits at that angle), min and max are the joint limits, calibrated is
the neutral standing pose. Every servo not being calibrated holds mid. Moves go through the servo
layer with the trims being edited, so what you see is what the backends will command.

Keys (one character each; a script is just a string of them):
    m mid   l min   h max   c calibrated (neutral stance)
    + or =  trim +step   -  trim -step   ] +5 steps   [ -5 steps   0 trim back to 0
    n or space  next servo   p  previous servo   w  write trims to the description   q  quit
"""

from __future__ import annotations

import time
from typing import Callable, Iterable

import numpy as np

from spider.robot.description import JOINT_NAMES, RobotDescription, neutral_joints, write_calibration
from spider.robot.servo import ServoLayer
from spider_real.robot import LEG_ORDER
from spider_real.servo_output import ServoOutput

MAX_TRIM_DEG = 30.0
HELP_LINE = "m mid, l min, h max, c calibrated, +/- trim, ]/[ x5, 0 zero, n next, p previous, w write, q quit"


class Calibrator:
    """Key-driven calibration session over a configured ServoOutput."""

    def __init__(self, desc: RobotDescription, output: ServoOutput, *, step_deg: float = 0.5,
                 stagger_s: float = 0.15, echo: Callable[[str], None] = print):
        self.desc, self.output, self.step_deg, self.echo = desc, output, step_deg, echo
        self.stagger_s = stagger_s  # legs come up one after another at the start
        self.trims = desc.trim_deg.copy()  # (8, 3) servo degrees, being edited
        self.saved_trims = self.trims.copy()
        self.neutral = neutral_joints(desc)
        self.index = 0  # joint being calibrated, 0..23 (leg-major)
        self.mode = "mid"

    @property
    def joint(self) -> tuple[int, int]:
        return divmod(self.index, 3)

    def target(self) -> np.ndarray:
        """Joint angles (8, 3): every servo at mid, the current one at its mode's angle."""
        q = self.desc.joint_at_mid_rad.copy()
        leg, j = self.joint
        q[leg, j] = {
            "mid": self.desc.joint_at_mid_rad[leg, j],
            "min": self.desc.joint_lower_rad[leg, j],
            "max": self.desc.joint_upper_rad[leg, j],
            "calibrated": self.neutral[leg, j],
        }[self.mode]
        return q

    def move(self, mask: np.ndarray | None = None) -> None:
        layer = ServoLayer(self.desc.with_trims(self.trims))
        self.output.write_ticks(layer.joints_to_ticks(self.target()), mask=mask)

    def describe(self) -> str:
        leg, j = self.joint
        board = self.desc.boards[self.desc.board_index[leg, j]].address
        return (f"{self.desc.leg_names[leg]} {JOINT_NAMES[j]} (board 0x{board:02x} channel {self.desc.channel[leg, j]}): "
                f"{self.mode}, trim {self.trims[leg, j]:+.1f} deg")

    def press(self, key: str) -> bool:
        """Handle one key; returns False when the session should end."""
        leg, j = self.joint
        modes = {"m": "mid", "l": "min", "h": "max", "c": "calibrated"}
        nudges = {"+": 1, "=": 1, "-": -1, "]": 5, "[": -5}
        if key == "q":
            return False
        if key in modes:
            self.mode = modes[key]
        elif key in nudges:
            self.trims[leg, j] = float(np.clip(self.trims[leg, j] + nudges[key] * self.step_deg, -MAX_TRIM_DEG, MAX_TRIM_DEG))
        elif key == "0":
            self.trims[leg, j] = 0.0
        elif key in ("n", " ", "\r", "\n"):
            self.index, self.mode = (self.index + 1) % 24, "mid"
        elif key == "p":
            self.index, self.mode = (self.index - 1) % 24, "mid"
        elif key == "w":
            self.save()
            return True
        else:
            self.echo(f"key {key!r}? {HELP_LINE}")
            return True
        self.move()
        self.echo(self.describe())
        return True

    def save(self) -> None:
        if self.desc.source is None:
            raise ValueError("the description has no file to write the calibration to")
        write_calibration(self.desc.source, self.trims)
        self.saved_trims = self.trims.copy()
        self.echo(f"trims written to {self.desc.source}")

    def run(self, keys: Iterable[str]) -> np.ndarray:
        """Start at mid, handle keys until 'q' or their end; returns the trims (8, 3) [servo deg]."""
        legs = np.zeros((8, 3), dtype=bool)
        for leg in LEG_ORDER:  # power the legs up one at a time, as RealRobot.activate does
            legs[leg] = True
            self.move(legs)
            time.sleep(self.stagger_s)
        self.echo(HELP_LINE)
        self.echo(self.describe())
        for key in keys:
            if not self.press(key):
                break
        if not np.array_equal(self.trims, self.saved_trims):
            self.echo("unsaved trim changes discarded (press w to write)")
        return self.trims
