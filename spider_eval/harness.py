"""Navigation runs in the sim on `spider run`'s own loop: ``session.build`` with a navigator, configured for evaluation.

What a ``NavHarness`` runs is what ``spider run --goal`` runs: the session's control loop
(spider/runtime/loop.py) with the sim backend, the gait engine, SLAM in step (deterministic for a
seed), the command stack with the navigator, and the navigator's observers
(spider/session/nav_setup.py ``attach_navigation``, which also attaches the sim's evaluation,
spider/observers/nav_evaluation.py). The harness only adds what evaluation needs around it:

- a world object (generated worlds) or a name, a static map or the live SLAM map;
- actions at given run times (``at``: send a goal, place a box, press a key), run by the loop;
- ``run(duration, until)``: tick for a while or until a condition, again and again;
- a ``TickRecorder`` observer with every tick's true pose, estimate and command source.

Evaluation only: the sim's truth (collisions, clearance, coverage) is never fed back.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from spider.navigation.navigator import NavConfig, Navigator
from spider.observers.nav_evaluation import NavEvaluation, NavTruth
from spider.runtime.stream import Snapshot
from spider.session.nav_setup import attach_navigation
from spider.session.options import RunOptions
from spider.session.session import Session, build


@dataclass
class NavRecord(NavTruth):
    """Every tick's truth and estimate, plus NavEvaluation's measures (collisions, clearance, coverage)."""

    t: list = field(default_factory=list)  # run time [s]
    truth: list = field(default_factory=list)  # (3,) every tick
    estimate: list = field(default_factory=list)
    sources: list = field(default_factory=list)
    wall_s: float = 0.0


class TickRecorder:
    """Observer: appends each snapshot's run time, true pose, pose estimate and command source to a NavRecord."""

    name = "tick-recorder"

    def __init__(self, record: NavRecord, t0: float) -> None:
        self.record, self.t0 = record, t0

    def publish(self, snap: Snapshot) -> None:
        r = self.record
        r.t.append(snap.t - self.t0)
        r.truth.append(snap.truth.pose)
        r.estimate.append(snap.pose)
        r.sources.append(snap.source)

    def close(self) -> None:
        pass


class NavHarness:
    """One sim run with a navigator on the session's loop; see the module docstring.

    ``world``: name, YAML path or a World. ``static_map``: plan on the world's true map (as
    ``--nav-map``) or on the live SLAM map. ``persons``: person sources of the stack (a panel's
    Stop). ``threaded``: the navigator plans in its own thread (as on the robot; SLAM stays in step).
    """

    def __init__(self, world: Any = "office", seed: int = 0, static_map: bool = True, threaded: bool = False,
                 nav_cfg: NavConfig | None = None, persons: Iterable[Any] = (), map_period_s: float = 2.0,
                 rule: str | None = None, explorer: dict | None = None, out: Path | None = None) -> None:
        from spider.robot.description import load_description
        from spider_sim.worlds.world import load_world

        world_obj = load_world(world) if isinstance(world, (str, Path)) else world
        desc = load_description()
        params = desc.gait_params()
        cfg = nav_cfg or NavConfig.for_robot(desc)
        if rule is not None:
            cfg.explorer = replace(cfg.explorer, rule=rule, **(explorer or {}))
        self.nav = Navigator(cfg, params.max_speed_mps, params.max_yaw_rate_rad_s,
                             static_map=world_obj.grid if static_map else None, threaded=threaded)
        opts = RunOptions(seed=seed, progress=False, duration_s=float("inf"), out=out or Path("runs") / "eval")
        self.session: Session = build(opts, persons=persons, navigator=self.nav, scripted=False, world=world_obj)
        self.robot, self.world, self.loop = self.session.robot, self.session.world, self.session.loop
        self.stream, self.stack, self.gait = self.session.stream, self.session.stack, self.session.gait
        self.evaluation: NavEvaluation = attach_navigation(self.session, self.nav, map_period_s=map_period_s)
        self.session.want_maps(map_period_s=map_period_s, debug_period_s=float("inf"))  # coverage is measured on them
        self.record = NavRecord()
        self.map: Any = None  # the last fresh_map
        self.evaluation.record = self.record
        self.spawn = self.session.spawn
        self.t0 = self.robot.now()
        self.session.stream.attach(TickRecorder(self.record, self.t0))

    # ---- one run ---------------------------------------------------------------------------
    def at(self, t: float, action: Callable[["NavHarness"], None]) -> None:
        """Run ``action(harness)`` once at run time ``t`` [s] (place a box, press a key, send a goal)."""
        self.loop.at(t, lambda _loop: action(self))

    def run(self, duration_s: float, until: Callable[["NavHarness"], bool] | None = None) -> NavRecord:
        """Tick for up to ``duration_s`` of sim time or until ``until(harness)``; returns the record."""
        rec = self.loop.run(duration_s, until=None if until is None else (lambda: until(self)))
        self.record.wall_s = rec.wall_s
        return self.record

    def close(self) -> None:
        self.nav.close()
        self.session.stream.close()
        self.robot.close()

    # ---- measures --------------------------------------------------------------------------
    @property
    def slam(self) -> Any:
        """The session's estimator (SLAM in step)."""
        return self.session.estimator

    def fresh_map(self) -> Any:
        """A map of everything SLAM has now (the loop's maps are up to ``map_period_s`` old)."""
        self.slam.request_map(0.05)
        self.map = self.slam.latest_map
        return self.map

    def coverage(self) -> float:
        """Share of the world's free area the latest map (``fresh_map`` or the loop's) knows as free."""
        return self.evaluation.coverage(self.map if self.map is not None else self.evaluation.map)

    def walked_m(self) -> float:
        tr = np.asarray(self.record.truth)
        return float(np.hypot(*np.diff(tr[:, :2], axis=0).T).sum()) if len(tr) > 1 else 0.0

    def metrics(self) -> dict:
        """What metrics.json gets for navigation (goals, collisions, clearance, exploration coverage)."""
        st = self.nav.status_dict()
        goals = st["goals"]
        return {
            "goals_reached": sum(1 for g in goals if g["status"] == "succeeded" and g.get("kind") != "explore"),
            "goals_failed": sum(1 for g in goals if g["status"] == "failed" and g.get("kind") != "explore"),
            "goals": [g for g in goals if g.get("kind") != "explore"],
            **self.evaluation.metrics(),
            "walked_m": self.walked_m(),
            "sim_s": self.record.t[-1] if self.record.t else 0.0,
            "wall_s": self.record.wall_s,
            "nav": {k: v for k, v in st.items() if k not in ("plan", "goals", "frontiers", "carrot")},
        }
