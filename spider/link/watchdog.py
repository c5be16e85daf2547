"""The robot-side watchdog: hold when commands stop, then a staged power-down (sit, then off).

States: ``idle`` (servos off), ``ok`` (valid commands arriving), ``hold`` (none for
``hold_after_s``: stop changing targets, keep the last pulses), ``sitting`` (none for
``power_down_after_s``: lower the body to the rest pose over ``sit_down_s``), ``off`` (power cut;
latched: the station must send power off, then on, to move again). Times on a monotonic clock.
As in ROS diff-drive controllers (a command older than 0.5 s is stale) and MAVLink's lost-link
failsafe; defaults 0.5 s and 2 s.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from spider.robot.description import RobotDescription


@dataclass(frozen=True)
class WatchdogConfig:
    hold_after_s: float = 0.5
    power_down_after_s: float = 2.0
    sit_down_s: float = 1.0  # 0: switch off at once
    rest_body_height_m: float = 0.045  # coxa axes above ground in the rest pose

    def __post_init__(self) -> None:
        if not 0 < self.hold_after_s <= self.power_down_after_s or self.sit_down_s < 0:
            raise ValueError("watchdog: need 0 < hold_after_s <= power_down_after_s and sit_down_s >= 0")


class Watchdog:
    """State machine over the time of the last valid command."""

    def __init__(self, config: WatchdogConfig | None = None):
        self.config = config or WatchdogConfig()
        self.state = "idle"
        self.last_command_t = 0.0
        self.trips: Counter[str] = Counter()  # "hold", "power_down"
        self.events: list[tuple[float, str]] = []  # (t, new state)

    def _enter(self, t: float, state: str) -> None:
        self.state = state
        self.events.append((t, state))

    def command(self, t: float, powered: bool) -> None:
        """A valid command arrived at ``t`` (with the power state it leaves)."""
        self.last_command_t = t
        want = "ok" if powered else "idle"
        if self.state != want:
            self._enter(t, want)

    def update(self, t: float) -> str:
        """Advance to time ``t``; returns the state (callers act on its changes)."""
        c, age = self.config, t - self.last_command_t
        if self.state == "ok" and age >= c.hold_after_s:
            self.trips["hold"] += 1
            self._enter(t, "hold")
        if self.state == "hold" and age >= c.power_down_after_s:
            self.trips["power_down"] += 1
            self._enter(t, "sitting" if c.sit_down_s > 0 else "off")
        if self.state == "sitting" and age >= c.power_down_after_s + c.sit_down_s:
            self._enter(t, "off")
        return self.state

    def sit_fraction(self, t: float) -> float:
        """Progress of the sit-down [0, 1]."""
        c = self.config
        if c.sit_down_s <= 0:
            return 1.0
        return float(np.clip((t - self.last_command_t - c.power_down_after_s) / c.sit_down_s, 0.0, 1.0))

    def rearm(self, t: float) -> None:
        """Power off requested by the station after a power-down: commands may move the robot again."""
        self._enter(t, "idle")


def rest_joints(desc: RobotDescription, body_height_m: float) -> np.ndarray:
    """Joint angles (8, 3) [rad] with the feet at the neutral radius and the body lowered."""
    from gait.kinematics import leg_ik, neutral_feet

    geom = desc.geometry()
    q, _ = leg_ik(geom, neutral_feet(geom, desc.stance_foot_radius_m, body_height_m, desc.foot_radius_m))
    return q
