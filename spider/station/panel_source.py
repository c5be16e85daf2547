"""The person at the station as a command source (spider/runtime/command_source.py protocol).

The web server (its own thread) calls ``submit`` with checked messages; the loop calls
``command(t)`` and ``events()`` every tick. Latest wins: the loop never waits on the browser and
the browser never queues motion. What the panel holds:

- a held command: Walk (button held or latched, joystick), a single leg (LegFoot / LegJoints:
  the original's single-leg mode, the leg stays where the person put it), or ServoPower(False)
  while the person keeps the servos off (as the keyboard source does);
- one-shot gait commands (ServoPower(True), SetPattern, Posture): given on one tick, then the
  held command again;
- loop events (SetMapping, LidarMode, Goal, CancelGoal, SetPose, GlobalLocalize) from ``events()``;
- lost legs (LegLost / LegRestored, one-shot gait commands): the set the person asked for, checked
  here as the gait would (at most ``8 - MIN_LEGS`` lost); a lost leg takes no single-leg command
  (the gait refuses one with a ValueError, which would end the loop);
- the acknowledged shadow-twin alarm (its time and kind): kept here, not in a page, so a reload or a
  second page agrees; a new alarm has a new time and shows again (as an acknowledged alarm in a
  SCADA alarm list stays listed until it clears, and a new one is unacknowledged);
- the panel's settings (drive speed and turn rate, gait pattern, body height, roll, pitch): what
  the person last chose, so a reloaded or a watching page shows the robot's state, not defaults.

Stop gives Stop for ``STOP_HOLD_S`` (long enough for the stack to cancel a navigator goal), then
the panel is idle (``None``: the navigator or a script may drive). The watchdog: a controlling page
that has sent nothing (its heartbeat is 10 Hz) for ``WATCHDOG_S`` or that disconnected holds Stop,
the link watchdog's rule. Every stop the person at the page did not ask for (watchdog, page closed,
control taken, a watching page's STOP) is announced: ``stopped`` (seq, why, by) goes to every page, so a
latched button un-latches and the page says why the robot stopped.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np

from gait.kinematics import LegGeometry, foot_positions, leg_ik
from gait.lost_legs import MIN_LEGS
from spider.runtime.vocabulary import (
    LEG_NAMES, CancelGoal, Command, GlobalLocalize, Goal, LegFoot, LegJoints, LegLost, LegRestored, LidarMode, LoopCommand, Posture,
    ServoPower, SetMapping, SetPattern, SetPose, Stop, Walk,
)

WATCHDOG_S = 0.5
STOP_HOLD_S = 0.5
STOP_WHY = ("watchdog", "closed", "take_over", "watcher")  # why a stop was not the controlling person's own


class PanelSource:
    """Latest-wins commands from the controlling browser; None while the panel is idle."""

    def __init__(self, geom: LegGeometry | None, clock: Callable[[], float] = time.monotonic) -> None:
        self.name = "station"
        self.done = False
        self.status = ""
        self.geom = geom  # the robot's leg geometry (set once the robot is open) for clamping foot targets
        self._clock = clock
        self._lock = threading.Lock()
        self._held: Command | None = None
        self._held_until = float("inf")  # wall time the held command expires (Stop)
        self._oneshot: list[Command] = []
        self._events: list[LoopCommand] = []
        self._last_heard: float | None = None  # wall time of the controller's last message; None: no controller
        self.watchdog_trips = 0
        self.watchdog_tripped = False
        self.commands_taken = 0
        self.stopped = {"seq": 0, "why": None, "by": None, "wall_s": None}  # the last stop not asked for by the controller
        self.lost: set[int] = set()  # the legs the person marked lost (the gait folds them at its next standing moment)
        self.gait_lost: Callable[[], tuple[int, ...]] = tuple  # the legs the gait has folded now (set by the station)
        self.acknowledged: dict | None = None  # {"t_s", "kind"} of the last twin alarm acknowledged
        self.settings = {"speed_mps": 0.1, "turn_rad_s": 0.5, "pattern": None, "height_m": None, "roll": 0.0, "pitch": 0.0}
        # something drives the robot on the person's behalf (the station's adaptation): it counts as moving, so the
        # watchdog, a closed page and a take-over stop it; ``interventions`` counts every command and stop the panel
        # holds, so that driver can see the person (or the watchdog) step in and end itself
        self.autonomous: Callable[[], bool] = lambda: False
        self.interventions = 0

    # ---- server side (web thread) ------------------------------------------------------------
    def heard(self) -> None:
        """The controlling page sent something (a heartbeat counts)."""
        with self._lock:
            self._last_heard = self._clock()
            self.watchdog_tripped = False

    def controller_gone(self, why: str = "closed", by: int | None = None) -> None:
        """The controlling page closed (``closed``) or page ``by`` took control (``take_over``): stop now."""
        with self._lock:
            self._last_heard = None
            if self._moving():
                self._hold(Stop(), STOP_HOLD_S)
                self.watchdog_trips += 1
                self.watchdog_tripped = True
                self._announce(why, by)

    def stop_from_watcher(self, by: int) -> None:
        """A watching page pressed STOP: it cannot drive, but any page may stop the robot (an e-stop is for everyone)."""
        with self._lock:
            moving = self._moving()
            self._hold(Stop(), STOP_HOLD_S)
            if moving:
                self._announce("watcher", by)

    @property
    def walking(self) -> bool:
        """The panel holds a Walk (a button held or latched, the joystick): what a latched button shows."""
        return isinstance(self._held, Walk)

    def submit(self, kind: str, p: dict) -> dict | None:
        """A checked message from the controlling page; returns a reply for the page or None."""
        reply = None
        with self._lock:
            self._last_heard = self._clock()
            self.watchdog_tripped = False
            self.commands_taken += 1
            if kind not in ("drive_settings", "lidar_mode"):
                self.interventions += 1  # the person acts on the robot: an adaptation under way ends
            if kind == "walk":
                v = (p["vx"], p["vy"], p["wz"])
                self._hold(Walk(*v) if any(v) else Stop(), float("inf") if any(v) else STOP_HOLD_S)
            elif kind == "stop":
                self._hold(Stop(), STOP_HOLD_S)
            elif kind == "power":
                if p["on"]:
                    self._oneshot.append(ServoPower(True))
                    if isinstance(self._held, ServoPower):
                        self._held = None
                else:
                    self._hold(ServoPower(False), float("inf"))
            elif kind == "pattern":
                self._oneshot.append(SetPattern(p["name"]))
                self.settings["pattern"] = p["name"]
            elif kind == "posture":
                self._oneshot.append(Posture(p["height_m"], p["roll"], p["pitch"]))
                self.settings.update(height_m=p["height_m"], roll=p["roll"], pitch=p["pitch"])
            elif kind in ("leg_foot", "leg_joints") and (p["leg"] in self.lost or p["leg"] in self.gait_lost()):
                reply = {"leg": p["leg"], "refused": f"{LEG_NAMES[p['leg']]} is lost (folded): restore it first"}
            elif kind == "leg_foot":
                target = np.asarray(p["xyz"], dtype=float)
                reached, ok = self.reachable_foot(p["leg"], target)
                self._hold(LegFoot(p["leg"], tuple(float(v) for v in reached)), float("inf"))
                reply = {"leg": p["leg"], "target": target.tolist(), "reached": reached.tolist(), "clamped": not ok}
            elif kind == "leg_joints":
                self._hold(LegJoints(p["leg"], tuple(float(v) for v in p["q"])), float("inf"))
            elif kind == "leg_lost":
                reply = self._leg_lost(p["leg"], p["lost"])
            elif kind == "ack_alarm":
                self.acknowledged = {"t_s": p["t_s"], "kind": p["kind"]}
            elif kind == "mapping":
                self._events.append(SetMapping(p["on"]))
            elif kind == "lidar_mode":
                self._events.append(LidarMode(p["rate_hz"], p["sector"]))
            elif kind == "goal":
                self._events.append(Goal(p["x"], p["y"], p["yaw"]))
            elif kind == "cancel_goal":
                self._events.append(CancelGoal())
            elif kind == "drive_settings":
                self.settings.update(speed_mps=p["speed_mps"], turn_rad_s=p["turn_rad_s"])
            elif kind == "set_pose":
                self._events.append(SetPose(p["x"], p["y"], p["yaw"]))
            elif kind == "global_localize":
                self._events.append(GlobalLocalize())
        return reply

    def _leg_lost(self, leg: int, lost: bool) -> dict:
        """Mark ``leg`` lost (folded) or restored; refused when fewer than MIN_LEGS would remain (holds the lock)."""
        new = self.lost | {leg} if lost else self.lost - {leg}
        if len(new) > 8 - MIN_LEGS:
            names = " ".join(LEG_NAMES[i] for i in sorted(self.lost))
            return {"leg": leg, "lost": lost, "lost_legs": sorted(self.lost),
                    "refused": f"{names} are lost already: at most {8 - MIN_LEGS} legs can be (a stable gait needs {MIN_LEGS})"}
        self.lost = new
        self._oneshot.append(LegLost(leg) if lost else LegRestored(leg))
        if isinstance(self._held, (LegFoot, LegJoints)):  # the gait leaves single-leg mode for it: stand
            self._hold(Stop(), STOP_HOLD_S)
        return {"leg": leg, "lost": lost, "lost_legs": sorted(self.lost), "refused": None}

    def reachable_foot(self, leg: int, target: np.ndarray) -> tuple[np.ndarray, bool]:
        """The foot point the leg will really go to (the target, or the nearest reachable point) and whether it is the target."""
        feet = foot_positions(self.geom, np.zeros((8, 3)))
        feet[leg] = target
        q, ok = leg_ik(self.geom, feet)
        return foot_positions(self.geom, q)[leg], bool(ok[leg])

    # ---- loop side (loop thread) -------------------------------------------------------------
    def command(self, t: float) -> Command | None:
        now = self._clock()
        with self._lock:
            if self._last_heard is not None and now - self._last_heard > WATCHDOG_S and self._moving():
                self._hold(Stop(), STOP_HOLD_S)  # the page went quiet: the link watchdog's rule
                self.watchdog_trips += 1
                self.watchdog_tripped = True
                self._announce("watchdog", None)
            if self._oneshot:
                c = self._oneshot.pop(0)
            else:
                if self._held is not None and now > self._held_until:
                    self._held = None
                c = self._held
            self.status = "" if c is None else f"station: {type(c).__name__}"
            return c

    def events(self) -> list[LoopCommand]:
        with self._lock:
            out, self._events = self._events, []
            return out

    # ---- helpers (hold the lock) -------------------------------------------------------------
    def _hold(self, c: Command, for_s: float) -> None:
        self.interventions += 1
        self._held = c
        self._held_until = self._clock() + for_s

    def _announce(self, why: str, by: int | None) -> None:
        self.stopped = {"seq": self.stopped["seq"] + 1, "why": why, "by": by, "wall_s": time.time()}

    def _moving(self) -> bool:
        return isinstance(self._held, (Walk, LegFoot, LegJoints)) or self.autonomous()
