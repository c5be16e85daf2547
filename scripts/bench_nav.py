"""Navigation benchmark: goals across worlds, planning time on a 40 x 40 m map, exploration vs explore_lite.

Prints ONE JSON object (progress on stderr):

- ``goals``: random reachable start/goal pairs (>= 3 m apart on the true map) across the built-in
  worlds (room, office, loop) and generated office-like worlds (spider_sim/worlds/floorplan.py: rooms,
  corridor, doors 0.85-1.1 m). Each world runs one sim session on `spider run`'s own
  loop (spider_eval/harness.py: session.build with the navigator, SLAM in step, the world's floor
  plan as the saved map); its goals are walked one after the other, each
  starting where the last ended. Per goal: success, collisions, path walked (truth) against the
  shortest path on the true map (robot centre, footprint radius kept), time against that shortest
  path at the gait's top speed. Goals: success >= 95 %, collisions 0, mean path ratio <= 1.2.
- ``unknown``: goals in buildings never mapped before: ``--unknown-worlds`` generated offices (seeds
  ``--unknown-seed``.., none of them the goals tier's), each one fresh sim session that starts with an
  empty map, SLAM live and no saved map, walking its share of ``--unknown-goals`` random goals in a row
  (the first ones lie in unknown space, planned through it and replanned as the map grows). Scored as
  ``goals`` (shortest path on the true map): success >= 95 %, collisions 0, mean path ratio <= 1.3; time
  reported (sim time per goal, and the tier's wall and sim time).
- ``planning``: A* + smoothing on a generated 40 x 40 m office at 5 cm (640 000 cells), random
  pairs >= 20 m apart: median, p90 and max wall time [ms], and CPU time of this process (the
  machine is shared: CPU time is what the plan itself costs). Goal <= 100 ms.
- ``exploration``: the office world, unknown at the start (SLAM map only), both rules
  (``gain``: ours, ``explore_lite``: the baseline) in the same harness: sim time and distance
  walked until 95 % of the reachable free area is mapped, coverage at the end, whether it ended by
  itself (the explorer found no frontier worth visiting: ``exploration_done_s``) and walked back to
  its start (``returned_home``, a reached goal); a run still going at the limit gets ``--finish-s``
  more to end and walk home (coverage is scored at the limit). Goal >= 95 % within 10 min of sim time.

Usage: python scripts/bench_nav.py [--pairs 50] [--explore-limit 600] [--workers 2] [--skip goals,unknown,planning]
       [--unknown-goals 50] [--unknown-worlds 10] [--unknown-seed 100]
       [--rules gain explore_lite] [--figure exploration.png]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")

from spider_eval.nav_scenarios import explore_scenario, goto_scenario  # noqa: E402


def planning_benchmark(pairs: int = 20, seed: int = 0) -> dict:
    from nav.costmap import Costmap
    from nav.planner import plan
    from spider.robot.description import load_description
    from spider.navigation.navigator import NavConfig
    from spider_sim.worlds.floorplan import office_grid

    grid, spawn = office_grid(width_m=39.0, height_m=39.0, rooms_x=8, seed=seed, corridor_m=2.0)
    cfg = NavConfig.for_robot(load_description())
    cm = Costmap(cfg.costmap)
    t0 = time.perf_counter()
    cm.update_map(grid.data, grid.resolution, grid.origin)
    full_ms = (time.perf_counter() - t0) * 1e3
    rng = np.random.default_rng(seed)
    free = np.argwhere(cm.cost < 100)
    plan(cm, spawn[:2], cm.cell_to_world(free[0]))  # compile
    times, cpu, lengths, fails = [], [], [], 0
    while len(times) < pairs:
        a, b = cm.cell_to_world(free[rng.integers(len(free))]), cm.cell_to_world(free[rng.integers(len(free))])
        if np.hypot(*(a - b)) < 20.0:
            continue
        t0, c0 = time.perf_counter(), time.process_time()
        p = plan(cm, a, b, cfg.planner)
        times.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
        lengths.append(p.length_m)
        fails += not p.ok
    d2 = grid.data.copy()
    d2[400:410, 400:410] = 100
    t0 = time.perf_counter()
    kind = cm.update_map(d2, grid.resolution, grid.origin)
    inc_ms = (time.perf_counter() - t0) * 1e3
    return {"map_m": [grid.shape[1] * grid.resolution, grid.shape[0] * grid.resolution], "cells": int(grid.data.size),
            "pairs": pairs, "plan_ms_median": float(np.median(times)), "plan_ms_p90": float(np.percentile(times, 90)),
            "plan_ms_max": float(np.max(times)), "plan_cpu_ms_median": float(np.median(cpu)), "plan_cpu_ms_max": float(np.max(cpu)),
            "path_m_mean": float(np.mean(lengths)), "failed": fails,
            "costmap_full_ms": full_ms, "costmap_incremental_ms": inc_ms, "incremental_kind": kind}


UNKNOWN_TARGETS = {"success_rate": 0.95, "collisions": 0, "path_ratio_mean": 1.3}


def goals_summary(goals: list[dict], worlds: list[str]) -> dict:
    """Success, collisions, path and time ratios of goal results (``goto_scenario``'s dicts)."""
    ok = [g for g in goals if g["success"]]
    ratios = [g["path_ratio"] for g in ok if g["path_ratio"]]
    tratios = [g["time_ratio"] for g in ok if g["time_ratio"]]
    return {
        "pairs": len(goals), "success_rate": len(ok) / len(goals), "collisions": int(sum(g["collisions"] for g in goals)),
        "path_ratio_mean": float(np.mean(ratios)) if ratios else None, "path_ratio_max": float(np.max(ratios)) if ratios else None,
        "time_ratio_mean": float(np.mean(tratios)) if tratios else None,
        "time_s_mean": float(np.mean([g["time_s"] for g in ok])) if ok else None,
        "time_s_max": float(np.max([g["time_s"] for g in ok])) if ok else None,
        "walked_m_total": float(sum(g["walked_m"] for g in goals)),
        "min_clearance_m": float(min(g["world_min_clearance_m"] for g in goals)),
        "failures": [{k: g[k] for k in ("world", "start", "goal", "status", "reason", "end_error_m")} for g in goals if not g["success"]],
        "per_world": {w: {"pairs": sum(1 for g in goals if g["world"] == w), "success": sum(1 for g in goals if g["world"] == w and g["success"])}
                      for w in worlds},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=50)
    ap.add_argument("--worlds", default="room,office,loop,gen0,gen1")
    ap.add_argument("--explore-limit", type=float, default=600.0, help="sim seconds per exploration run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip", default="", help="comma list of parts to skip: goals, unknown, planning, exploration")
    ap.add_argument("--unknown-goals", type=int, default=50, help="goals of the unknown-building tier (all its worlds together)")
    ap.add_argument("--unknown-worlds", type=int, default=10, help="generated worlds of the unknown-building tier")
    ap.add_argument("--unknown-seed", type=int, default=100, help="seed of its first world (genSEED, genSEED+1, ...)")
    ap.add_argument("--rules", nargs="+", default=["gain", "explore_lite"],
                    help="exploration rules to run: gain, explore_lite, or RULE:KEY=VALUE,... (ExplorerConfig overrides)")
    ap.add_argument("--explore-world", default="office", help="world to explore (built-in name or genN)")
    ap.add_argument("--finish-s", type=float, default=300.0,
                    help="sim seconds after the limit for a run still going to end by itself and walk home (coverage is scored at the limit)")
    ap.add_argument("--figure", default="", help="write the exploration figure (final maps, paths, coverage vs time) to this PNG")
    args = ap.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    t_start = time.perf_counter()
    out: dict = {"machine": {"cpus": os.cpu_count(), "load_avg_start": os.getloadavg()[0]}}
    if "planning" not in skip:
        out["planning"] = planning_benchmark()
        print(f"[planning] {out['planning']}", file=sys.stderr)
    worlds = args.worlds.split(",")
    per = [args.pairs // len(worlds) + (i < args.pairs % len(worlds)) for i in range(len(worlds))]
    jobs = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        if "exploration" not in skip:
            import tempfile

            tmp = Path(tempfile.mkdtemp(prefix="bench_nav_"))
            for rule in args.rules:
                save = str(tmp / f"{len(jobs)}.npz") if args.figure else None
                jobs.append(("explore", pool.submit(explore_scenario, rule, args.explore_limit, args.explore_world, args.seed, save,
                                                    args.finish_s)))
        if "goals" not in skip:
            for i, (w, n) in enumerate(zip(worlds, per)):
                if n:
                    jobs.append(("goals", pool.submit(goto_scenario, w, n, args.seed + i)))
        unknown_worlds = [f"gen{args.unknown_seed + i}" for i in range(args.unknown_worlds)]
        if "unknown" not in skip:
            k = len(unknown_worlds)
            for i, w in enumerate(unknown_worlds):
                n = args.unknown_goals // k + (i < args.unknown_goals % k)
                if n:
                    jobs.append(("unknown", pool.submit(goto_scenario, w, n, args.unknown_seed + i, 3.0, False)))
        goals, unknown, explore = [], [], []
        t_unknown = time.perf_counter()
        for kind, fut in [(k, f) for k, f in jobs]:
            res = fut.result()
            {"goals": goals, "unknown": unknown}[kind].extend(res) if kind != "explore" else explore.append(res)
        unknown_wall_s = time.perf_counter() - t_unknown
    if goals:
        out["goals"] = goals_summary(goals, worlds)
    if unknown:
        u = goals_summary(unknown, unknown_worlds)
        u.update(sim_s_total=float(sum(g["time_s"] for g in unknown)), wall_s=unknown_wall_s if not goals and not explore else None,
                 targets=UNKNOWN_TARGETS,
                 met=bool(u["success_rate"] >= UNKNOWN_TARGETS["success_rate"] and u["collisions"] == 0
                          and u["path_ratio_mean"] is not None and u["path_ratio_mean"] <= UNKNOWN_TARGETS["path_ratio_mean"]))
        out["unknown"] = u
    if explore:
        for e in explore:  # the coverage-vs-time table of the README
            cvt = e.get("coverage_vs_time") or []
            e["coverage_at_s"] = {str(int(T)): next((c for t, c in reversed(cvt) if t <= T), 0.0)
                                  for T in (60, 100, 200, 300, 400, 500, 600) if T <= args.explore_limit}
        out["exploration"] = {e["rule"]: e for e in explore}
        if args.figure:
            from spider_eval.nav_figure import exploration_figure

            out["figure"] = str(exploration_figure([(str(tmp / f"{i}.npz"), e) for i, e in enumerate(explore)], args.figure))
    out["wall_s"] = time.perf_counter() - t_start
    print(json.dumps(out, default=lambda v: v.tolist() if isinstance(v, np.ndarray) else str(v)))


if __name__ == "__main__":
    main()
