"""The station's "adapt": Intelligent Trial and Error on the station's own running robot, with the person watching.

The same ``Adaptation`` (spider/adaptation/ite.py) as `spider adapt`, driven the same way (propose,
run the trial, tell, until done), but each trial runs on the loop the station already drives: the
same robot, the same SLAM, the same map. A trial is a gait change and walking commands given by
``AdaptSource``, a command source at the bottom of the loop's command stack (under the person and
the navigator, so the panel always outranks it), executed tick by tick in the loop's thread:

1. stand; turn in place toward the trial's heading when the robot's own heading is not free;
2. stand, take the candidate gait (spider.station.adapt_runner.swap_gait: a new gait engine
   with the same odometry, so SLAM sees no jump; the feet slide to the new stance at the servos'
   speed, as when a robot starts with a new description);
3. walk ``walk_s`` forward, stand, walk ``walk_s`` back, stand (out and back, as `spider adapt`).

Measured on the station's estimator, never on the sim's truth: the SLAM poses of the forward walk
after ``warmup_s`` (spider.session.adapt_trial.measure, scored as the repertoire scores).

The robot stays in the area it has mapped: before each trial the heading is chosen on the live map
so that the walk (``speed_mps x walk_s + margin_m``) sweeps only known-free cells with the robot's
footprint (spider/adaptation/free_heading.py); no such heading ends the adaptation and says so. While it
walks, a guard on the estimated pose ends a walk early where the footprint would leave the cells
known free at the trial's start.

Stop always wins: any command or stop the panel holds (its Stop, the watchdog, a closed page, a
take-over, a watching page's STOP, a drive button, a goal) ends the adaptation on that tick
("stopped by the person"); the robot stands and keeps the gait it had; nothing restarts it but
the button. At a normal end the best measured gait is put on the robot and written to the run
folder as ``adapt_gait.yaml`` (the ``gait:`` section), ``adapt_description.yaml`` (the robot
description with it: ``spider run --description``) and ``adapt.json`` (every trial).
"""

from __future__ import annotations

import json
import math
import shutil
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gait.engine import GaitEngine
from gait.params import gait_params_from, merge_gait_settings
from spider.adaptation.free_heading import choose_heading, is_safe, safe_centres
from spider.runtime.vocabulary import Stop, Walk

OUTPUT_FILES = ("adapt_gait.yaml", "adapt_description.yaml", "adapt.json")
PHASE_LABELS = {"settle": "coming to a stand", "stand": "standing", "swap": "taking the gait", "turn": "turning toward the free space"}
STOP_WHY = {"watchdog": "the page went quiet: watchdog", "closed": "the driving page was closed",
            "take_over": "another page took control", "watcher": "STOP on a watching page"}


@dataclass(frozen=True)
class AdaptConfig:
    """The station's adaptation settings (those of `spider adapt`, plus the map margin)."""

    budget_s: float = 120.0  # robot time the trials may take [s]
    max_trials: int = 15
    alpha: float = 0.9
    speed_mps: float = 0.2  # commanded forward speed of a trial
    walk_s: float = 4.0  # out, and as long back [s]
    warmup_s: float = 1.0  # the start of the forward walk not measured [s]
    margin_m: float = 0.2  # free space needed beyond speed x walk_s (the gait's stopping distance and drift) [m]
    pause_s: float = 1.0  # standing between the walks
    turn_rad_s: float = 0.4
    turn_tolerance_rad: float = 0.08
    turn_timeout_s: float = 25.0
    settle_s: float = 3.0  # longest wait for the robot to stand still


def gait_params_for(desc: Any, gait: dict) -> Any:
    """GaitParams of a candidate's ``gait:`` mapping over the robot description's (ValueError if invalid)."""
    return gait_params_from(merge_gait_settings(desc.gait_defaults, gait), desc.stance_foot_radius_m,
                            desc.stance_body_height_m, desc.foot_radius_m)


def swap_gait(session: Any, params: Any) -> GaitEngine:
    """The loop's gait engine replaced (loop thread, robot standing) by one with ``params``, keeping its odometry and posture."""
    loop = session.loop
    old = loop.gait
    new = GaitEngine(old.geom, params)
    new.odom = old.odom  # the same integrated odometry: SLAM's priors go on without a jump
    new.height_m, new.lean = float(old.height_m), np.array(old.lean, dtype=float)  # slews to the new height from here
    loop.replace_gait(new)
    session.gait = new
    return new


def _wrap(a: float) -> float:
    return float((a + math.pi) % (2 * math.pi) - math.pi)


class AdaptSource:
    """Command source (loop thread): executes one trial's plan tick by tick, records the SLAM poses, watches the panel."""

    name = "adapt"
    done = False  # never ends the run

    def __init__(self, runner: "AdaptRunner") -> None:
        self.runner = runner
        self.status = ""
        self.plan: list[tuple] | None = None
        self.i, self.t0 = 0, None
        self.finished = threading.Event()
        self.aborted: str | None = None
        self.marks: dict[str, float] = {}  # phase label -> absolute robot time it started / ended
        self.flags: dict[str, Any] = {}
        self.slam: list[tuple[float, np.ndarray]] = []
        self._slam_seq = -1

    @property
    def active(self) -> bool:
        return self.plan is not None and self.aborted is None and not self.finished.is_set()

    def execute(self, plan: list[tuple]) -> None:
        """Start ``plan`` (web or worker thread); ``finished`` is set when it ends or is aborted."""
        self.marks, self.flags, self.slam, self.aborted = {}, {}, [], None
        self.i, self.t0, self._slam_seq = 0, None, -1
        self.finished.clear()
        self.plan = plan

    def abort(self, why: str) -> None:
        if self.plan is not None and not self.finished.is_set():
            self.aborted = why
            self.plan = None
            self.finished.set()

    def command(self, t: float):  # noqa: ANN201 - a gait command or None
        plan = self.plan
        if plan is None:
            return None
        why = self.runner.intervened()
        if why is not None:  # the person (or the watchdog) stepped in: Stop on this tick
            self.abort(why)
            return Stop()
        loop = self.runner.session.loop
        now = t + loop.t_start
        snap = self.runner.session.stream.latest
        if snap is not None and snap.slam_pose is not None and snap.slam_seq != self._slam_seq:
            self._slam_seq = snap.slam_seq
            self.slam.append((float(snap.slam_stamp), np.array(snap.slam_pose, dtype=float)))
        if self.t0 is None:
            self.t0 = now
            phase = plan[self.i]
            self.marks[f"{phase[0]}:{self.i}"] = now
            label = PHASE_LABELS[phase[0]] if phase[0] != "walk" else ("walking out" if phase[1] > 0 else "walking back")
            self.status = f"adapt: {label}"
        done, c = self._phase(plan[self.i], now - self.t0, now, snap, loop)
        if done:
            self.marks[f"end:{self.i}"] = now
            self.i, self.t0 = self.i + 1, None
            if self.i >= len(plan):
                self.plan = None
                self.finished.set()
        return c

    def _phase(self, phase: tuple, dt: float, now: float, snap: Any, loop: Any) -> tuple[bool, Any]:
        kind = phase[0]
        cfg = self.runner.cfg
        if kind == "settle":
            return loop.gait.standing_still or dt >= cfg.settle_s, Stop()
        if kind == "stand":
            return dt >= phase[1], Stop()
        if kind == "swap":  # ("swap", params, label): only while the robot stands, never mid-stride
            if loop.gait.mode != "stand":
                if dt < cfg.settle_s:
                    return False, Stop()
                self.abort("the robot did not come to a stand to change its gait")
                return True, Stop()
            swap_gait(self.runner.session, phase[1])
            self.runner.gait_label = phase[2]
            return True, Stop()
        if kind == "turn":
            err = _wrap(phase[1] - float(snap.pose[2])) if snap is not None else 0.0
            if abs(err) <= cfg.turn_tolerance_rad:
                return True, Stop()
            if dt >= cfg.turn_timeout_s:
                self.flags["turn_failed"] = err
                return True, Stop()
            rate = min(cfg.turn_rad_s, max(0.15, 1.5 * abs(err)))
            return False, Walk(wz=math.copysign(rate, err))
        if kind == "walk":  # ("walk", vx, duration)
            vx, duration = phase[1], phase[2]
            if dt >= duration:
                return True, Stop()
            if snap is not None and self.runner.safe is not None:
                yaw = float(snap.pose[2])
                ahead = np.asarray(snap.pose[:2], dtype=float) + math.copysign(0.08, vx) * np.array([math.cos(yaw), math.sin(yaw)])
                s, res, origin = self.runner.safe
                if not is_safe(s, res, origin, ahead):  # the footprint would leave the cells known free: end this walk
                    self.flags.setdefault("guard", []).append(round(now, 2))
                    return True, Stop()
            return False, Walk(vx=vx)
        raise ValueError(f"unknown trial phase {kind!r}")


class AdaptRunner:
    """The adaptation behind the station's "adapt" button: a worker thread driving ``Adaptation`` through ``AdaptSource``."""

    def __init__(self, session: Any, panel: Any, candidates: list | None, cfg: AdaptConfig | None = None,
                 repertoire: Path | None = None, unavailable: str = "", description_path: Path | None = None) -> None:
        self.session, self.panel, self.cfg = session, panel, cfg or AdaptConfig()
        self.candidates = candidates or []
        self.repertoire, self.unavailable = repertoire, unavailable
        self.description_path = description_path
        self.desc = session.robot.description
        from spider.robot.footprint import footprint_radius_m

        self.radius_m = footprint_radius_m(self.desc)
        self.source = AdaptSource(self)
        session.stack.sources.append(self.source)  # the lowest priority: person > navigator > scripts > this
        panel.autonomous = lambda: self.source.active  # the watchdog, a closed page, a take-over stop it
        self.adaptation = None
        self.safe: tuple[np.ndarray, float, tuple] | None = None  # (safe centres, resolution, origin) of this trial
        self.thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._view: dict[str, Any] = {"state": "idle"}
        self.baseline = (0, 0)  # the panel's (interventions, stopped seq) when the adaptation started
        self.start_map = None  # the map when the person pressed adapt (the area it had mapped)
        self.gait_label = "the robot's own gait"  # what the robot walks with now

    # ---- the page -----------------------------------------------------------------------------
    def hello(self) -> dict:
        return {"available": bool(self.candidates), "why": self.unavailable, "candidates": len(self.candidates),
                "repertoire": None if self.repertoire is None else str(self.repertoire),
                "budget_s": self.cfg.budget_s, "walk_s": self.cfg.walk_s, "speed_mps": self.cfg.speed_mps}

    def view(self) -> dict:
        with self._lock:
            v = dict(self._view)
        v["available"] = bool(self.candidates)
        if v.get("state") == "running":
            v["phase"] = self.source.status.removeprefix("adapt: ") if self.source.active else v.get("phase", "")
        return v

    def intervened(self) -> str | None:
        """Why the adaptation must end now, if the panel held a command or a stop since it started (any thread)."""
        p = self.panel
        if p.done:
            return "the station closed"
        if p.interventions == self.baseline[0]:
            return None
        why = STOP_WHY.get(p.stopped["why"]) if p.stopped["seq"] != self.baseline[1] else None
        return "stopped by the person" + (f" ({why})" if why else "")

    def _set(self, **kw: Any) -> None:
        with self._lock:
            self._view = {**self._view, **kw}

    # ---- start (web thread) -------------------------------------------------------------------
    def start(self) -> dict:
        """The person pressed "adapt": start unless it cannot (the reason is the reply)."""
        if not self.candidates:
            return {"ok": False, "reason": self.unavailable or "no repertoire"}
        if self.thread is not None and self.thread.is_alive():
            return {"ok": False, "reason": "adaptation already running"}
        snap = self.session.stream.latest
        if snap is None or not snap.powered:
            return {"ok": False, "reason": "servos are off: switch them on first"}
        if self.panel.walking:
            return {"ok": False, "reason": "the robot is being driven from the panel: stop it first"}
        if snap.map is None:
            return {"ok": False, "reason": "no map yet: wait for SLAM's first map"}
        nav = snap.nav or {}
        if nav.get("state") not in (None, "idle", "succeeded", "failed", "canceled"):
            return {"ok": False, "reason": "a navigation goal is under way: cancel it first"}
        from spider.adaptation.ite import Adaptation

        c = self.cfg
        self.adaptation = Adaptation(self.candidates, alpha=c.alpha, max_trials=c.max_trials, budget_s=c.budget_s)
        self._view = {"state": "running", "trial": 0, "trials": [], "reason": None, "phase": "starting",
                      "prior_best_mps": float(max(x.prior for x in self.candidates)), "downloads": [], "applied": None}
        self.start_map = snap.map
        self.baseline = (self.panel.interventions, self.panel.stopped["seq"])
        self.thread = threading.Thread(target=self._run, name="station-adapt", daemon=True)
        self.thread.start()
        return {"ok": True, "reason": f"adapting: {len(self.candidates)} candidate gaits, budget {c.budget_s:g} s"}

    # ---- the worker ---------------------------------------------------------------------------
    def _wait(self) -> bool:
        """Until the source's plan ends; False if it was aborted (or the station closes)."""
        while not self.source.finished.wait(0.1):
            why = self.intervened()
            if why is not None:  # normally the source sees it first, on the loop's tick
                self.source.abort(why)
        return self.source.aborted is None

    def _run(self) -> None:
        a, c = self.adaptation, self.cfg
        try:
            while (index := a.propose()) is not None:
                if (why := self.intervened()) is not None:
                    a.stop(why)
                    break
                cand = a.candidates[index]
                k = len(a.trials) + 1
                snap = self.session.stream.latest
                grid = snap.map
                need = c.speed_mps * c.walk_s + c.margin_m
                heading, where = choose_heading(grid.data, grid.resolution, tuple(grid.origin), snap.pose, need, self.radius_m)
                self._set(trial=k, behaviour=cand.label, descriptor=[round(float(v), 2) for v in cand.descriptor],
                          predicted_mps=round(float(cand.prior), 4), heading=None if heading is None else round(heading, 3),
                          free_ahead_m=round(where["longest_m"], 2))
                if heading is None:
                    a.stop(f"no free heading: the mapped free space around the robot is {where['longest_m']:.2f} m at most, "
                           f"a trial needs {need:.2f} m")
                    break
                self.safe = (safe_centres(grid.data, grid.resolution, self.radius_m), float(grid.resolution), tuple(grid.origin))
                plan = [("settle",)]
                if abs(_wrap(heading - float(snap.pose[2]))) > c.turn_tolerance_rad:
                    plan += [("turn", heading), ("settle",)]
                plan += [("swap", gait_params_for(self.desc, cand.gait), f"trial {k}'s gait, {cand.label}"), ("stand", 0.5), ("walk", c.speed_mps, c.walk_s),
                         ("settle",), ("stand", c.pause_s), ("walk", -c.speed_mps, c.walk_s), ("settle",), ("stand", c.pause_s)]
                self.source.execute(plan)
                if not self._wait():
                    a.stop(self.source.aborted)
                    break
                r = self._measure(plan)
                a.tell(index, r["performance"], r["speed_mps"], r["turn_rad"], r["robot_s"], detail=r)
                mu, _ = a.predict()
                untried = np.ones(len(mu), dtype=bool)
                untried[[t.index for t in a.trials]] = False
                self._set(trials=self._history(), prior_best_mps=round(float(mu[untried].max()), 4) if untried.any() else None,
                          robot_s=round(a.robot_s, 1), best=self._best())
            a.done  # noqa: B018 - sets the reason of a normal end
        except Exception as exc:  # noqa: BLE001 - the page must learn why it ended, and the robot stands
            a.stop(f"failed: {type(exc).__name__}: {exc}")
            self.source.abort(a.reason)
        self._finish()

    def _measure(self, plan: list[tuple]) -> dict:
        """What SLAM measured over the forward walk (after the warm-up), and the trial's robot time."""
        from spider.session.adapt_trial import measure

        src, c = self.source, self.cfg
        walk = next(i for i, p in enumerate(plan) if p[0] == "walk")
        t0, t1 = src.marks[f"walk:{walk}"], src.marks[f"end:{walk}"]
        stamps = np.array([s for s, _ in src.slam], dtype=float)
        poses = np.array([p for _, p in src.slam], dtype=float).reshape(-1, 3)
        m = measure(stamps, poses, t0 + c.warmup_s, t1)
        start, end = src.marks[f"{plan[0][0]}:0"], src.marks[f"end:{len(plan) - 1}"]
        return {**{k: float(v) for k, v in m.items()}, "robot_s": float(end - start), "walked_s": float(t1 - t0),
                "guarded": bool(src.flags.get("guard")), "turn_failed": "turn_failed" in src.flags}

    def _history(self) -> list[dict]:
        a = self.adaptation
        return [{"trial": k + 1, "label": a.candidates[t.index].label, "predicted_mps": round(a.candidates[t.index].prior, 4),
                 "performance_mps": round(t.performance, 4), "speed_mps": round(t.speed_mps, 4) if math.isfinite(t.speed_mps) else None,
                 "turn_rad": round(t.turn_rad, 4) if math.isfinite(t.turn_rad) else None, "robot_s": round(t.robot_s, 2),
                 "guarded": bool(t.detail.get("guarded"))} for k, t in enumerate(a.trials)]

    def _best(self) -> dict | None:
        a = self.adaptation
        if a.best is None:
            return None
        return {"label": a.candidates[a.best.index].label, "performance_mps": round(a.best.performance, 4)}

    def _finish(self) -> None:
        """Normal end: the best gait onto the robot; always: the outputs written and the page told why it ended."""
        a = self.adaptation
        stopped = a.reason is not None and a.reason.startswith(("stopped by the person", "the station closed"))
        applied = None
        if a.best is not None and not stopped and not self.panel.done:
            cand = a.candidates[a.best.index]
            self.source.execute([("settle",), ("swap", gait_params_for(self.desc, cand.gait), cand.label), ("settle",)])
            if self._wait():
                applied = cand.label
            else:
                a.stop(self.source.aborted)
                stopped = True
        downloads = self._write(a)
        self._set(state="stopped" if stopped else "done", reason=a.reason, applied=applied, downloads=downloads,
                  trials=self._history(), best=self._best(), robot_s=round(a.robot_s, 1), phase="", gait_now=self.gait_label)

    def _write(self, a: Any) -> list[str]:
        """adapt.json, and for the best trial the gait section and the description with it, in the run folder."""
        from spider.paths import DEFAULT_DESCRIPTION
        from spider.session.sweep_report import gait_section, replace_gait_section

        out = getattr(self.session, "out_dir", None)
        if out is None:
            return []
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        best = a.best
        summary = {"repertoire": None if self.repertoire is None else str(self.repertoire), "candidates": len(a.candidates),
                   "trials": len(a.trials), "robot_s": round(a.robot_s, 2), "stopped": a.reason, "history": self._history(),
                   "chosen": None if best is None else {**self._history()[a.trials.index(best)],
                                                         "gait": a.candidates[best.index].gait}}
        (out / "adapt.json").write_text(json.dumps(summary, indent=2) + "\n")
        files = ["adapt.json"]
        if best is not None:
            c = a.candidates[best.index]
            section = gait_section(merge_gait_settings(self.desc.gait_defaults, c.gait),
                                   f"station adapt: {c.label}, {best.performance:.3f} m/s measured by SLAM")
            (out / "adapt_gait.yaml").write_text(section)
            shutil.copyfile(self.description_path or DEFAULT_DESCRIPTION, out / "adapt_description.yaml")
            replace_gait_section(out / "adapt_description.yaml", section)
            files = ["adapt_gait.yaml", "adapt_description.yaml", "adapt.json"]
        return [f"/download/{name}" for name in files]
