"""The bare control loop: a gait driving a robot at 50 Hz on the robot's clock, nothing else.

No command stack, estimator or stream: what the walking tests, the gait and physics benchmarks
and the link's end-to-end test need to drive the twin (or any backend) and measure it. The full
loop with SLAM and observers is spider/runtime/loop.py.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

from gait.commands import ServoPower
from spider.runtime.vocabulary import Command
from spider.robot.hal import TICK_S

DT = TICK_S  # control tick [s] (50 Hz, the PCA9685 frame)


@dataclass
class Drive:
    """What one ``drive`` call did."""

    ticks: int = 0
    sleep_s: float = 0.0  # wall time inside robot.sleep_until (physics in the sim, waiting on the robot) [s]


def power_on(robot: Any, gait: Any, dt: float = DT) -> None:
    """Servo power on as the loop does it: the gait's sit pose first, then the servos."""
    robot.command_joints(gait.step(ServoPower(True), dt))
    robot.set_servo_power(True)


def drive(robot: Any, gait: Any, command: Command | Callable[[float], Command | None] | None, duration_s: float,
          dt: float = DT, on_tick: Callable[[int], Any] | None = None, until: Callable[[], bool] | None = None) -> Drive:
    """Tick gait -> robot for ``duration_s`` [s] of robot time (or until ``until()``).

    ``command``: sent on the first tick only (the gait holds it), or a function of the time since
    the start [s] asked every tick (None: keep the last). ``on_tick(k)`` runs after each tick's
    ``sleep_until`` (measure there).
    """
    out = Drive()
    t0 = robot.now()
    for k in range(int(round(duration_s / dt))):
        t = robot.now()
        c = command(t - t0) if callable(command) else (command if k == 0 else None)
        robot.command_joints(gait.step(c, dt))
        w = time.perf_counter()
        robot.sleep_until(t0 + (k + 1) * dt)
        out.sleep_s += time.perf_counter() - w
        out.ticks += 1
        if on_tick is not None:
            on_tick(k)
        if until is not None and until():
            break
    return out
