"""Recovery behaviours when the robot is stuck (Nav2's behaviour tree in one small sequence).

Stuck means: no plan to the goal, or an obstacle in the way that a replan does not avoid, or no
progress along the plan for a while. Each time the navigator is stuck it asks ``next()`` for the
next behaviour of the sequence replan -> wait -> back off -> rotate to look; after
``max_rounds`` passes through the sequence it gives up, with the reason it was stuck.
A behaviour is a gait twist held for a time (pure data; the navigator executes it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Behaviour:
    name: str  # replan, wait, back_off, rotate
    twist: tuple[float, float, float]  # (vx, vy, wz) body frame, held for duration_s
    duration_s: float


@dataclass(frozen=True)
class RecoveryConfig:
    max_rounds: int = 2  # passes through the sequence before giving up
    wait_s: float = 2.0
    back_off_m: float = 0.15
    back_off_speed_mps: float = 0.08
    rotate_rad: float = math.pi / 2
    rotate_speed_rad_s: float = 0.5


class Recovery:
    """The sequence of behaviours for one goal; ``reset()`` once the robot makes progress again."""

    SEQUENCE = ("replan", "wait", "back_off", "rotate")

    def __init__(self, cfg: RecoveryConfig | None = None) -> None:
        self.cfg = cfg or RecoveryConfig()
        self.tries = 0
        self.history: list[str] = []

    def reset(self) -> None:
        self.tries = 0

    @property
    def exhausted(self) -> bool:
        return self.tries >= self.cfg.max_rounds * len(self.SEQUENCE)

    def next(self, back_direction: tuple[float, float] = (-1.0, 0.0)) -> Behaviour | None:
        """The next behaviour, or None when the tries are used up (give up). ``back_direction``: unit (x, y) body frame."""
        if self.exhausted:
            return None
        name = self.SEQUENCE[self.tries % len(self.SEQUENCE)]
        self.tries += 1
        self.history.append(name)
        c = self.cfg
        if name == "replan":
            return Behaviour(name, (0.0, 0.0, 0.0), 0.0)
        if name == "wait":
            return Behaviour(name, (0.0, 0.0, 0.0), c.wait_s)
        if name == "back_off":
            bx, by = back_direction
            n = math.hypot(bx, by) or 1.0
            v = c.back_off_speed_mps
            return Behaviour(name, (v * bx / n, v * by / n, 0.0), c.back_off_m / v)
        return Behaviour(name, (0.0, 0.0, c.rotate_speed_rad_s), c.rotate_rad / c.rotate_speed_rad_s)
