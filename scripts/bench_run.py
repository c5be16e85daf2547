"""Benchmark of the full stack in the sim (physics + lidar + gait + SLAM, no viewer): rtf and time per stage.

    .venv/bin/python scripts/bench_run.py [--world office] [--route office_loop] [--duration 30] [--rrd]

Prints ONE JSON object: ``rtf`` (sim seconds per wall second, the whole `spider run` code path
including the final optimisation and map), ``stage_share`` (fraction of wall time per stage:
physics, lidar, gait, slam, viz (the state stream: snapshots and their observers), io, other) and the raw seconds. The lidar's share is measured
by replaying the same run's ticks without the lidar (physics only) and subtracting. ``rtf_cpu``
(sim seconds per CPU second of this process) is what an idle core would give: on a shared
machine the wall-clock ``rtf`` also counts the time other processes held the CPU. Both count the
loop and the final optimisation and map, not the start-up (imports, MuJoCo model compile).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def physics_only_s(world: str, route: str, duration_s: float, seed: int) -> float:
    """Wall time of the same loop's physics without the lidar (gait and commands as in the run)."""
    from gait.engine import GaitEngine
    from spider.runtime.command_source import ScriptSource
    from spider.runtime.drive import drive, power_on
    from spider_sim.robot import SimRobot

    robot = SimRobot(world=world, seed=seed, lidar=False)
    d = robot.description
    gait = GaitEngine(d.geometry(), d.gait_params())
    source = ScriptSource.from_route(route)
    power_on(robot, gait)
    return drive(robot, gait, source.command, duration_s - robot.now()).sleep_s


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--world", default="office")
    parser.add_argument("--route", default="office_loop")
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rrd", action="store_true", help="also record a Rerun file (measures the viz stage)")
    args = parser.parse_args()

    from spider.session.options import RunOptions
    from spider.session.session import execute

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        opts = RunOptions(world=args.world, route=args.route, duration_s=args.duration, seed=args.seed, out=out,
                          rrd=Path(tmp) / "run.rrd" if args.rrd else None, progress=False)
        print(f"bench_run: {args.duration:g} s of sim in '{args.world}' (route {args.route}) ...", file=sys.stderr)
        _, metrics = execute(opts, echo=None)
        cpu_s = metrics["cpu_s"]  # the same span as wall_s: the loop, the final optimisation and map
    st = metrics["stage_wall_s"]
    print("bench_run: physics without the lidar ...", file=sys.stderr)
    physics = min(physics_only_s(args.world, args.route, args.duration, args.seed), st["physics"])
    wall = metrics["wall_s"]
    stages = {
        "physics": physics,
        "lidar": st["physics"] - physics,
        "gait": st["gait"],
        "slam": st["slam"] + st["slam_finish"],
        "viz": st["viz"] + st.get("publish", 0.0),  # observers of the stream and building its snapshots
        "io": st["robot_io"] + st["command"] + st["log"],
    }
    stages["other"] = max(wall - sum(stages.values()), 0.0)
    result = {
        "world": args.world,
        "route": args.route,
        "sim_s": metrics["sim_s"],
        "wall_s": wall,
        "rtf": metrics["rtf"],
        "rtf_goal": 5.0,
        "cpu_s": round(cpu_s, 3),
        "rtf_cpu": round(metrics["sim_s"] / cpu_s, 3),  # sim s per CPU s: the rtf on an idle core
        "stage_share": {k: round(v / wall, 3) for k, v in stages.items()},
        "stage_wall_s": {k: round(v, 3) for k, v in stages.items()},
        "stage_ms_per_sim_s": {k: round(1000 * v / metrics["sim_s"], 1) for k, v in stages.items()},
        "scans": metrics["scans"],
        "ate_rmse_m": metrics.get("ate_rmse_m"),
        "map_precision": metrics.get("map_precision"),
        "falls": metrics["falls"],
        "viewer": "rrd" if args.rrd else "none",
        "machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}",
        "load_avg_1min": round(float(np.loadtxt("/proc/loadavg", usecols=0)), 2) if Path("/proc/loadavg").exists() else None,
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
