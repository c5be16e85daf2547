"""Benchmark the twin: real-time factor of the standing spider without and with the sweeping lidar.

Usage: ``python scripts/bench_sim.py [--world office] [--sim-seconds 10] [--repeats 3]``
Prints ONE JSON object on stdout (progress on stderr):
  physics_rtf   sim seconds per wall second, robot standing, lidar off (the world's walls present)
  lidar_rtf     the same with the lidar sweeping (the rays due in each 2 ms physics step cast then)
  steps_per_s   physics steps per wall second, lidar off (and lidar_steps_per_s with it)
  lidar_us_per_step  what the lidar adds to one physics step [us]
  *_cpu         the same per CPU second of this process (robust when the machine is shared)
  lidar_c_speed  whether the lidar stepped through spider_sim/lidar_kernel.py (else the bindings)
plus the machine (cpu model, cores, load average). Sim and lidar are single-threaded (one core;
``--pin`` also pins the process to one core). Each figure is the best of ``--repeats`` runs (on a
shared machine the best run is the least disturbed one); the medians are reported beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def pin_to_one_core() -> int | None:
    """Run on a single core (the first one allowed); returns it, or None where unsupported."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


def measure_rtf(world: str, lidar: bool, sim_seconds: float, settle_s: float = 0.5) -> tuple[float, float, float]:
    """Sim seconds per wall second and per CPU second of a standing spider, and the timestep [s]."""
    from spider.robot.description import neutral_joints
    from spider_sim.robot import SimRobot

    robot = SimRobot(world=world, seed=0, lidar=lidar)
    robot.set_servo_power(True)
    robot.command_joints(neutral_joints(robot.description))
    robot.sleep_until(settle_s)
    robot.scans()
    t0_sim, t0_wall, t0_cpu = robot.now(), time.perf_counter(), time.process_time()
    t, scans = t0_sim, 0
    while t < t0_sim + sim_seconds - 1e-9:  # a 50 Hz loop that holds the pose, as a standing robot's would
        t = round(t + 0.02, 9)
        robot.sleep_until(t)
        scans += len(robot.scans())
    wall, cpu = time.perf_counter() - t0_wall, time.process_time() - t0_cpu
    if lidar and scans < sim_seconds * robot.description.lidar.rate_hz * 0.9:
        raise RuntimeError(f"lidar produced only {scans} scans in {sim_seconds} s")
    return (robot.now() - t0_sim) / wall, (robot.now() - t0_sim) / cpu, robot.dt


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", default="office", help="built-in world or map YAML (default: office)")
    parser.add_argument("--sim-seconds", type=float, default=10.0, help="sim time per run [s]")
    parser.add_argument("--repeats", type=int, default=3, help="runs per configuration; the best one counts")
    parser.add_argument("--pin", action="store_true", help="pin the process to one core")
    args = parser.parse_args()

    import mujoco

    from spider_sim.lidar_kernel import mujoco_functions

    c_speed = mujoco_functions() is not None
    core = pin_to_one_core() if args.pin else None
    runs: dict[str, list[float]] = {"physics": [], "lidar": [], "physics_cpu": [], "lidar_cpu": []}
    for rep in range(args.repeats):
        for kind in ("physics", "lidar"):
            rtf, rtf_cpu, dt = measure_rtf(args.world, kind == "lidar", args.sim_seconds)
            runs[kind].append(rtf)
            runs[kind + "_cpu"].append(rtf_cpu)
            print(f"run {rep + 1}/{args.repeats} {kind}: rtf {rtf:.1f} (per cpu s {rtf_cpu:.1f})", file=sys.stderr)
    best = {k: max(v) for k, v in runs.items()}
    result = {
        "physics_rtf": round(best["physics"], 2),
        "lidar_rtf": round(best["lidar"], 2),
        "steps_per_s": round(best["physics"] / dt),
        "lidar_steps_per_s": round(best["lidar"] / dt),
        "lidar_us_per_step": round((1 / best["lidar"] - 1 / best["physics"]) * dt * 1e6, 1),
        "physics_rtf_cpu": round(best["physics_cpu"], 2),
        "lidar_rtf_cpu": round(best["lidar_cpu"], 2),
        "lidar_us_per_step_cpu": round((1 / best["lidar_cpu"] - 1 / best["physics_cpu"]) * dt * 1e6, 1),
        "physics_rtf_median": round(statistics.median(runs["physics"]), 2),
        "lidar_rtf_median": round(statistics.median(runs["lidar"]), 2),
        "lidar_c_speed": c_speed,
        "world": args.world,
        "sim_seconds_per_run": args.sim_seconds,
        "repeats": args.repeats,
        "timestep_s": dt,
        "machine": {
            "cpu_model": cpu_model(),
            "cores": os.cpu_count(),
            "pinned_core": core,
            "load_average_1min": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
        },
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
