"""One adaptation trial on the robot: walk a gait out and back through the run loop, measured by SLAM.

The trial is a `spider run` (spider/session/session.py build + run) with the candidate gait merged
over the robot description's and a short command script: power on, walk forward ``walk_s``, stop,
walk back ``walk_s`` (so the robot stays near its start, inside the area it has mapped), stop.
What is measured is the robot's own estimate, the SLAM trajectory, never the sim's ground truth:
over the forward leg after ``warmup_s``, the displacement along the heading at the window's start
and the heading change, scored like the repertoire (spider_sim's walk_performance: speed minus
2 m/s per rad/s of turn), and the heading drift per metre the adaptation trims against. On the robot each trial is its own session: the servos power down
between trials and SLAM restarts at the robot's current pose.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

# as the repertoire's performance (spider_sim.envs.gait_eval.walk_performance; tests/test_adapt.py keeps them equal)
HEADING_PENALTY_M_PER_RAD = 2.0
POWER_ON_S = 1.0  # from power_on to the first walk (the stand-up)
PAUSE_S = 1.0  # standing between the forward and the return leg, and at the end


def trial_script(speed_mps: float, walk_s: float) -> str:
    """The command file of one trial (spider/runtime/command_file.py format)."""
    t1 = POWER_ON_S + walk_s
    t2 = t1 + PAUSE_S
    return (f"# spider adapt trial: out {walk_s:g} s and back\n0 power_on\n{POWER_ON_S:g} forward {speed_mps:g}\n"
            f"{t1:g} stop\n{t2:g} backward {speed_mps:g}\n{t2 + walk_s:g} stop\n{t2 + walk_s + PAUSE_S:g} stop\n")


def measure(stamps: np.ndarray, poses: np.ndarray, t0: float, t1: float) -> dict[str, float]:
    """Speed along the start heading, heading change and drift (deg per metre forward) of an estimated trajectory between t0 and t1 [s]."""
    inside = np.flatnonzero((stamps >= t0) & (stamps <= t1))
    if len(inside) < 2:
        return {"speed_mps": float("nan"), "turn_rad": float("nan"), "performance": float("nan"), "window_s": 0.0,
                "drift_deg_per_m": float("nan")}
    a, b = inside[0], inside[-1]
    span = float(stamps[b] - stamps[a])
    yaw0 = poses[a, 2]
    d = poses[b, :2] - poses[a, :2]
    forward = float(d[0] * np.cos(yaw0) + d[1] * np.sin(yaw0))
    turn = float(np.sum((np.diff(poses[a:b + 1, 2]) + np.pi) % (2 * np.pi) - np.pi))
    speed = forward / span
    drift = float(np.degrees(turn) / forward) if abs(forward) > 1e-3 else float("nan")
    return {"speed_mps": speed, "turn_rad": turn, "window_s": span, "drift_deg_per_m": drift,
            "performance": speed - HEADING_PENALTY_M_PER_RAD * abs(turn) / span}


def run_trial(opts: Any, gait: dict[str, Any], out_dir: Path, speed_mps: float = 0.2, walk_s: float = 4.0,
              warmup_s: float = 1.0, persons: Any = ()) -> dict[str, Any]:
    """Run one trial (``opts``: spider.session.options.RunOptions naming the backend); what SLAM measured.

    ``persons``: person command sources (the station's) that outrank the trial's script, so a person's
    Stop stops the robot at once, mid-trial; the caller then calls ``Adaptation.stop()``.
    """
    from spider.session.session import build

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    script = out_dir / "commands.txt"
    script.write_text(trial_script(speed_mps, walk_s))
    trial_opts = replace(opts, commands=script, route=None, duration_s=None, out=out_dir, progress=False)
    session = build(trial_opts, persons=list(persons), scripted=True, gait=gait)
    record = session.run()
    est = session.estimator
    est.finish()
    stamps, poses = est.trajectory()
    stamps, poses = np.asarray(stamps, dtype=float), np.asarray(poses, dtype=float).reshape(-1, 3)
    m = measure(stamps, poses, POWER_ON_S + warmup_s, POWER_ON_S + walk_s)
    back = measure(stamps, poses, POWER_ON_S + walk_s + PAUSE_S, POWER_ON_S + 2 * walk_s + PAUSE_S)
    return {**m, "robot_s": float(record.sim_s), "return_speed_mps": back["speed_mps"], "scans_mapped": int(len(stamps))}


def run_adaptation(adaptation: Any, opts: Any, out_dir: Path, speed_mps: float = 0.2, walk_s: float = 4.0,
                   echo: Any = None, persons: Any = ()) -> Any:
    """Drive an ``Adaptation`` (spider/adaptation/ite.py) to its end on the robot of ``opts``: propose, run, tell.

    Ctrl-C ends it as a person's Stop does (``adaptation.stop``); the trials so far stay. Returns the adaptation.
    """
    try:
        while (index := adaptation.propose()) is not None:
            c = adaptation.candidates[index]
            n = len(adaptation.trials) + 1
            gait = adaptation.gait_of(index)
            r = run_trial(opts, gait, Path(out_dir) / "trials" / f"{n:02d}", speed_mps=speed_mps, walk_s=walk_s,
                          persons=persons)
            if adaptation.done:  # stopped by a person during the trial: that trial does not count
                break
            t = adaptation.tell(index, r["performance"], r["speed_mps"], r["turn_rad"], r["robot_s"], detail=r,
                                drift_deg_per_m=r["drift_deg_per_m"])
            if echo is not None:
                trim = f", trim {t.heading_trim:+.3f}" if t.heading_trim else ""
                echo(f"trial {n}: {c.label}{trim}: predicted {c.prior:.3f}, measured {t.performance:.3f} m/s "
                     f"(speed {r['speed_mps']:.3f} m/s, drift {r['drift_deg_per_m']:+.2f} deg/m) {r['robot_s']:.0f} s")
    except KeyboardInterrupt:
        adaptation.stop("interrupted")
    return adaptation
