"""Benchmark the gait for the legs that work: speed and heading drift with lost legs vs the intact gait.

For the intact robot, each single lost leg and L2 + L3 lost: the engine folds the lost legs
(gait: lost_legs) and walks the twin at the same command (0.2 m/s forward, the description's
default pattern, tetrapod); ground truth measures the speed after the start-up transient, the
heading drift per metre walked, falls, the least stability margin the engine reported and how
close the folded feet came to the floor. Prints one JSON object to stdout (progress to stderr).
    .venv/bin/python scripts/bench_lost_legs.py [--hold-s 12] [--speed 0.2]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gait import commands as cmd  # noqa: E402
from gait.engine import GaitEngine  # noqa: E402
from se2 import wrap  # noqa: E402
from spider_eval.trace import make_sim, run  # noqa: E402

SETTLE_S = 2.0  # start-up transient left out of the speed [s]
CASES = [(), *[(leg,) for leg in range(8)], (1, 2)]


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def walk(lost: tuple[int, ...], speed_mps: float, hold_s: float) -> dict:
    """Walk the twin with ``lost`` legs folded; ground-truth speed, heading drift, fall, margins, folded-foot clearance."""
    robot, _ = make_sim()
    d = robot.description
    engine = GaitEngine(d.geometry(), replace(d.gait_params(), lost_legs=lost))
    run(robot, engine, None, 0.5)  # fold the lost legs
    margins, lowest = [], []

    def command(t: float):
        margins.append(engine.stability_margin_m)
        lowest.append(float(robot.foot_sites()[list(lost), 2].min()) if lost else np.inf)
        return cmd.Walk(speed_mps) if t == 0.0 else None

    trace = run(robot, engine, command, hold_s)
    a = trace.arrays()
    k = int(round(SETTLE_S / 0.02))
    p, t = a["pose"], a["t"]
    dx, dy = p[-1, 0] - p[k, 0], p[-1, 1] - p[k, 1]
    c, s = np.cos(p[k, 2]), np.sin(p[k, 2])
    forward = c * dx + s * dy  # along the heading at the end of the transient
    dist = float(np.hypot(p[-1, 0] - p[0, 0], p[-1, 1] - p[0, 1]))
    turn = float(np.sum(wrap(np.diff(p[:, 2]))))
    names = [cmd.LEG_NAMES[i] for i in lost]
    return {
        "lost": names,
        "pattern": engine.pattern_name,
        "planned_speed_mps": round(float(engine.twist[0]), 4),
        "speed_mps": round(float(forward / (t[-1] - t[k])), 4),
        "heading_drift_deg_per_m": round(float(np.degrees(turn) / max(dist, 1e-9)), 2),
        "fell": trace.fell(),
        "min_margin_m": round(float(np.min(margins[1:])), 4),
        "folded_foot_min_height_m": None if not lost else round(float(np.min(lowest)), 4),
        "folded_foot_contact_ticks": int(np.sum(a["contacts"][:, list(lost)])) if lost else 0,
        "ik_clamped_ticks": int(engine.ik_clamped_ticks),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hold-s", type=float, default=12.0, help="walking time per case [s]")
    ap.add_argument("--speed", type=float, default=0.2, help="commanded forward speed [m/s]")
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows = []
    for lost in CASES:
        row = walk(lost, args.speed, args.hold_s)
        _log(json.dumps(row))
        rows.append(row)
    intact = rows[0]["speed_mps"]
    for row in rows:
        row["speed_fraction"] = round(row["speed_mps"] / intact, 3)
    print(json.dumps({"command_mps": args.speed, "hold_s": args.hold_s, "settle_s": SETTLE_S, "cases": rows,
                      "wall_s": round(time.perf_counter() - t0, 1)}, indent=1))


if __name__ == "__main__":
    main()
