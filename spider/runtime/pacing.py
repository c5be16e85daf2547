"""How the loop waits for its next tick: three small strategies behind one question.

Each answers "wait until tick ``t`` is due; did we overrun?" for one kind of run:

- ``SimPace``: the sim as fast as it can. ``robot.sleep_until`` steps the physics; nothing else
  waits and nothing overruns: a run is deterministic for a seed.
- ``RealtimePace``: the sim held to the wall clock. ``sleep_until`` steps the physics (that is
  work), then the strategy sleeps until the tick's wall time.
- ``WallPace``: the robot's clock is the wall clock (the real robot, the link): ``sleep_until``
  is the wait itself.

A tick *overruns* when the loop reaches its wait after the tick is already due: the work since the
last wake-up (a late wake-up included) took longer than what was left of the period. This is what
ROS's ``Rate.sleep()`` reports as a missed cycle. As in ROS the schedule is absolute (a wake-up a
few ms late takes time from the next tick, not a new start), and a loop more than one period behind
starts its schedule again from now, so one stall is one overrun, not one per tick run back to back
to catch up. Paced strategies keep each tick's work time [s] (wake-up to the next wait) in
``tick_work_s``, so a long tick can be told from a late wake-up.
"""

from __future__ import annotations

import array
import math
import time
from typing import Protocol

from spider.robot.hal import Robot


class Pace(Protocol):
    """One way of waiting for the next tick."""

    name: str
    tick_work_s: array.array  # work per tick [s] (empty for the sim as fast as it can)
    slept_s: float  # wall time spent sleeping to hold the wall clock beyond the robot's own wait [s]

    def start(self, t_start: float) -> None:
        """The run starts at robot time ``t_start`` [s] (now on the wall clock too)."""
        ...

    def wait(self, robot: Robot, tick_t: float) -> tuple[float, bool]:
        """Bring the robot's clock to ``tick_t`` [s]; returns (the tick actually waited for, overran)."""
        ...


class SimPace:
    """The sim as fast as it can: ``sleep_until`` steps the physics, never an overrun."""

    name = "sim"

    def __init__(self) -> None:
        self.tick_work_s = array.array("d")
        self.slept_s = 0.0

    def start(self, t_start: float) -> None:
        pass

    def wait(self, robot: Robot, tick_t: float) -> tuple[float, bool]:
        robot.sleep_until(tick_t)
        return tick_t, False


class RealtimePace:
    """The sim held to the wall clock: physics to ``tick_t``, then sleep to the tick's wall time."""

    name = "realtime"

    def __init__(self, period_s: float) -> None:
        self.period_s = float(period_s)
        self.tick_work_s = array.array("d")  # a flat array: nothing for the GC to walk
        self.slept_s = 0.0
        self._t0 = 0.0
        self._wall0 = 0.0
        self._woke = 0.0

    def start(self, t_start: float) -> None:
        self._t0 = t_start
        self._wall0 = self._woke = time.perf_counter()

    def wait(self, robot: Robot, tick_t: float) -> tuple[float, bool]:
        robot.sleep_until(tick_t)  # stepping the physics is work, not waiting
        now = time.perf_counter()
        due = self._wall0 + (tick_t - self._t0)
        self.tick_work_s.append(now - self._woke)
        overran = now > due
        if not overran:
            time.sleep(due - now)
            self.slept_s += time.perf_counter() - now
        elif now > due + self.period_s:  # more than a period behind: the schedule starts again from now
            self._wall0 += now - due
        self._woke = time.perf_counter()
        return tick_t, overran


class WallPace:
    """The robot's clock is the wall clock: ``sleep_until`` is the wait; a tick already due is skipped to the next."""

    name = "wall"

    def __init__(self, period_s: float) -> None:
        self.period_s = float(period_s)
        self.tick_work_s = array.array("d")
        self.slept_s = 0.0  # the robot's sleep_until is the wait (counted as physics, as waiting on the robot)
        self._t0 = 0.0
        self._woke = 0.0

    def start(self, t_start: float) -> None:
        self._t0 = t_start
        self._woke = time.perf_counter()

    def wait(self, robot: Robot, tick_t: float) -> tuple[float, bool]:
        self.tick_work_s.append(time.perf_counter() - self._woke)
        overran = robot.now() > tick_t
        if overran:  # due already: wait for the next tick ahead on the same schedule
            k = math.ceil((robot.now() - self._t0) / self.period_s)
            tick_t = self._t0 + k * self.period_s
        robot.sleep_until(tick_t)
        self._woke = time.perf_counter()
        return tick_t, overran


PACES = ("sim", "realtime", "wall")


def make_pace(name: str, period_s: float) -> Pace:
    """The strategy for ``LoopConfig.pace``: sim, realtime or wall."""
    if name == "sim":
        return SimPace()
    if name == "realtime":
        return RealtimePace(period_s)
    if name == "wall":
        return WallPace(period_s)
    raise ValueError(f"unknown pace '{name}' (one of {', '.join(PACES)})")
