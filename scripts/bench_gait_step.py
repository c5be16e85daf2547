"""Benchmark the gait engine alone: wall time of one GaitEngine.step (a 50 Hz tick) per scenario, no sim.

Prints one JSON object to stdout. The top-level numbers are the tetrapod walk at 0.2 m/s.
    .venv/bin/python scripts/bench_gait_step.py [--ticks 5000]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gait import commands as cmd  # noqa: E402
from gait.engine import GaitEngine  # noqa: E402
from spider.robot.description import load_description  # noqa: E402

DT = 0.02  # control tick [s]
WARMUP_TICKS = 200  # walking started and steady before the clock runs
SCENARIOS: dict[str, list[cmd.GaitCommand]] = {  # commands sent before the warm-up
    "walk_tetrapod": [cmd.Walk(0.2, 0.0, 0.0)],
    "turn_tetrapod": [cmd.Walk(0.1, 0.05, 0.5)],
    "walk_ripple": [cmd.SetPattern("ripple"), cmd.Walk(0.15, 0.0, 0.2)],
    "walk_wave": [cmd.SetPattern("wave"), cmd.Walk(0.05, 0.0, 0.0)],
    "stand": [],
    "single_leg_foot": [cmd.LegFoot(2, (0.0, 0.3, 0.05))],
}


def time_scenario(commands: list[cmd.GaitCommand], ticks: int) -> np.ndarray:
    """Per-tick wall time [us] of ``ticks`` steps after the commands and a warm-up -> (ticks,)."""
    d = load_description()
    params = d.gait_params()
    engine = GaitEngine(d.geometry(), params)
    for c in commands:
        engine.step(c, DT)
    for _ in range(WARMUP_TICKS):
        engine.step(None, DT)
    out = np.empty(ticks)
    clock = time.perf_counter_ns
    for k in range(ticks):
        t0 = clock()
        engine.step(None, DT)
        out[k] = clock() - t0
    return out / 1e3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=5000, help="timed ticks per scenario")
    args = ap.parse_args()
    stats = {}
    for name, commands in SCENARIOS.items():
        us = time_scenario(commands, args.ticks)
        stats[name] = {"median_us": round(float(np.median(us)), 1), "p99_us": round(float(np.percentile(us, 99)), 1),
                       "mean_us": round(float(np.mean(us)), 1)}
        print(f"{name}: {stats[name]}", file=sys.stderr, flush=True)
    main_case = stats["walk_tetrapod"]
    print(json.dumps({"gait_step_us_median": main_case["median_us"], "gait_step_us_p99": main_case["p99_us"],
                      "gait_step_us_mean": main_case["mean_us"], "scenarios": stats,
                      "config": {"ticks": args.ticks, "dt_s": DT, "warmup_ticks": WARMUP_TICKS}}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
