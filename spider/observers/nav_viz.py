"""The navigator in the Rerun recording: an observer of the state stream next to spider/observers/viz.py's viewer.

Entities (timeline ``robot_time``, world frame, z up, as spider/observers/viz.py):

    world/nav/plan        the latest global plan (line strip), logged when it changes
    world/nav/path        the path walked towards the current goal (pose estimate), twice a second
    world/nav/goal        the current goal (point)
    world/nav/frontiers   the frontier goals the explorer considered (points), when exploring

It logs into whatever recording is current (the viewer's ``rr.init`` + ``rr.save``/spawn), so it
adds to the same .rrd. Attach it with ``stream.attach(NavRerun(rr))`` after the viewer.
"""

from __future__ import annotations

from typing import Any

import numpy as np

Z_M = 0.03  # drawn just above the floor


def _lift(xy: np.ndarray) -> np.ndarray:
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return np.column_stack([xy, np.full(len(xy), Z_M)])


class NavRerun:
    """Logs ``Snapshot.nav`` (the navigator's status dict) and the walked path to Rerun."""

    def __init__(self, rr: Any, path_period_s: float = 0.5) -> None:
        self.rr = rr
        self.path_period_s = path_period_s
        self._plan_id: int | None = None
        self._goal: Any = None
        self._path: list[np.ndarray] = []
        self._next_path_t = 0.0
        self._frontiers_id: int | None = None
        rr.log("world/nav/plan", rr.LineStrips3D.from_fields(colors=[(230, 160, 30)], radii=[0.015]), static=True)
        rr.log("world/nav/path", rr.LineStrips3D.from_fields(colors=[(150, 60, 200)], radii=[0.012]), static=True)
        rr.log("world/nav/goal", rr.Points3D.from_fields(colors=[(230, 60, 30)], radii=[0.06]), static=True)
        rr.log("world/nav/frontiers", rr.Points3D.from_fields(colors=[(40, 200, 200)], radii=[0.05]), static=True)

    def publish(self, snap: Any) -> None:
        nav = snap.nav
        if not nav:
            return
        rr = self.rr
        goal = nav.get("goal")
        if goal != self._goal:
            self._goal, self._path = goal, []
            rr.set_time("robot_time", duration=snap.t)
            rr.log("world/nav/goal", rr.Points3D(_lift(np.array(goal[:2], dtype=float)) if goal else np.zeros((0, 3))))
        plan = nav.get("plan")
        if id(plan) != self._plan_id:
            self._plan_id = id(plan)
            rr.set_time("robot_time", duration=snap.t)
            rr.log("world/nav/plan", rr.LineStrips3D([_lift(plan)] if plan is not None and len(plan) > 1 else []))
        fr = nav.get("frontiers")
        if nav.get("exploring") and id(fr) != self._frontiers_id:
            self._frontiers_id = id(fr)
            rr.set_time("robot_time", duration=snap.t)
            rr.log("world/nav/frontiers", rr.Points3D(_lift(np.array(fr, dtype=float)) if fr else np.zeros((0, 3))))
        if goal is not None and snap.t >= self._next_path_t:
            self._next_path_t = snap.t + self.path_period_s
            self._path.append(np.asarray(snap.pose[:2], dtype=float))
            if len(self._path) > 1:
                rr.set_time("robot_time", duration=snap.t)
                rr.log("world/nav/path", rr.LineStrips3D([_lift(np.array(self._path))]))

    def close(self) -> None:
        pass
