"""`spider eval`: the navigation regression suite, scenarios run in parallel on Ray (local or a cluster).

A scenario is a world x seed walked through random reachable goals (``goto``), or a world x seed x
rule explored from scratch (``explore``): spider_eval/nav_scenarios.py, the same code as
scripts/bench_nav.py. Each scenario is one Ray task (one CPU). Outputs in --out: ``goals.csv``
(one row per goal), ``explore.csv`` (one row per exploration run), ``summary.json`` and
``eval.png`` (path ratio per goal and coverage against sim time). Needs the [scale] extra (ray, matplotlib).
A stop signal (Ctrl-C, SIGTERM, SIGHUP) stops waiting, shuts the local Ray down (no process left
behind) and writes the scenarios finished so far (summary.json "interrupted" names the signal).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
from pathlib import Path
from typing import Any

from spider.cli.inputs import OUTPUT_DIR
from spider.errors import ConfigError

HELP = "run the navigation scenario suite (goals across worlds, exploration) in parallel on Ray"
EXAMPLES = """examples:
  spider eval --out runs/eval                                   # room, office, loop, gen0: 5 goals each, both exploration rules
  spider eval --worlds office gen1 --goals 10 --seeds 0 1 2     # world x seed x goals
  spider eval --no-explore --goals 3 --num-cpus 2
  spider eval --no-goto --explore-worlds office gen2                # exploration only
  spider eval --address ray://head:10001 --seeds 0 1 2 3 4 5 6 7   # an existing Ray cluster
"""

GOAL_COLUMNS = ["world", "seed", "goal", "start", "status", "reason", "success", "end_error_m", "time_s", "walked_m", "shortest_m",
                "path_ratio", "time_ratio", "collisions"]
EXPLORE_COLUMNS = ["world", "seed", "rule", "limit_s", "coverage_at_limit", "walked_at_limit_m", "time_to_95_s", "distance_to_95_m",
                   "coverage_end", "ended_by_itself", "ended", "end_reason", "exploration_done_s", "returned_home", "home_s",
                   "home_error_m", "sim_s", "walked_m", "collisions", "explore_goals", "blacklisted"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--worlds", nargs="+", default=["room", "office", "loop", "gen0"],
                   help="built-in worlds or genN (a generated office, seed N) (default: room office loop gen0)")
    p.add_argument("--seeds", nargs="+", type=int, default=[0], help="sim seeds (each world x seed is one scenario)")
    p.add_argument("--goals", type=int, default=5, help="random goals per goto scenario (default 5)")
    p.add_argument("--min-goal-distance-m", type=float, default=3.0, help="each goal at least this far from the last (default 3 m)")
    p.add_argument("--no-goto", action="store_true", help="skip the goto scenarios (exploration only)")
    p.add_argument("--no-explore", action="store_true", help="skip the exploration scenarios")
    p.add_argument("--explore-worlds", nargs="+", default=["office"], help="worlds to explore (default office)")
    p.add_argument("--rules", nargs="+", default=["gain", "explore_lite"], help="exploration rules (default: both)")
    p.add_argument("--explore-limit-s", type=float, default=600.0, help="sim seconds per exploration run (default 600)")
    p.add_argument("--finish-s", type=float, default=0.0,
                   help="sim seconds more for a run still exploring at the limit to end by itself and walk home (default 0)")
    p.add_argument("--out", type=OUTPUT_DIR, default=Path("runs/eval"), help="output directory")
    p.add_argument("--address", default=None, help="Ray cluster to join (e.g. auto, ray://HOST:10001); default: start a local Ray")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")


def _goto_task(world: str, n: int, seed: int, min_dist_m: float) -> list[dict]:
    from spider_eval.nav_scenarios import goto_scenario

    return [dict(r, seed=seed) for r in goto_scenario(world, n, seed, min_dist_m)]


def _explore_task(world: str, rule: str, limit_s: float, seed: int, finish_s: float = 0.0) -> dict:
    from spider_eval.nav_scenarios import explore_scenario

    row = explore_scenario(rule, limit_s, world, seed, finish_s=finish_s)
    end = row.get("exploration") or {}  # the navigator's account of how the exploration ended (spider/navigation/navigator.py)
    if end.get("ended") is None:  # the harness stopped the run first (after limit_s + finish_s)
        end = {"ended": "running", "reason": f"still exploring when the run stopped at {row['sim_s']:.0f} s"}
    return dict(row, seed=seed, ended=end["ended"], end_reason=end["reason"])


def validate(args: argparse.Namespace) -> None:
    """Every name checked before Ray starts (clear errors naming the valid choices)."""
    from nav.explorer import RULES
    from spider.session.backends import builtin_sim_worlds as builtin_worlds

    for w in list(args.worlds) + list(args.explore_worlds):
        if w not in builtin_worlds() and not (w.startswith("gen") and w[3:].isdigit()):
            raise ConfigError(f"unknown world '{w}'; choose built-in worlds ({', '.join(builtin_worlds())}) or genN (a generated office)")
    bad = sorted(set(args.rules) - set(RULES))
    if bad:
        raise ConfigError(f"unknown exploration rule(s) {', '.join(bad)}; choose from: {', '.join(RULES)}")
    if args.goals < 1:
        raise ConfigError(f"--goals must be >= 1 (random goals per goto scenario), got {args.goals}; "
                          "to run only the exploration scenarios give --no-goto")
    if args.no_goto and args.no_explore:
        raise ConfigError("--no-goto and --no-explore together leave no scenario to run")
    if args.num_cpus is not None and args.num_cpus < 1:
        raise ConfigError(f"--num-cpus must be >= 1 (each scenario takes one CPU), got {args.num_cpus}")
    if not args.min_goal_distance_m >= 0:
        raise ConfigError(f"--min-goal-distance-m must be >= 0 m, got {args.min_goal_distance_m:g}")
    if not args.explore_limit_s > 0:
        raise ConfigError(f"--explore-limit-s must be > 0 s, got {args.explore_limit_s:g}")
    if not args.finish_s >= 0:
        raise ConfigError(f"--finish-s must be >= 0 s, got {args.finish_s:g}")


def run_suite(args: argparse.Namespace) -> tuple[list[dict], list[dict]]:
    import ray
    from tqdm import tqdm

    from spider.cli.sweep import init_ray

    from spider.robot.lifecycle import deferred, reinstall_stop_handlers, stop_signal

    started = init_ray(args.address, args.num_cpus)
    reinstall_stop_handlers()  # ray.init put its own SIGTERM handler (sys.exit) in place of ours
    try:
        goto = ray.remote(num_cpus=1)(_goto_task)
        explore = ray.remote(num_cpus=1)(_explore_task)
        refs: dict[Any, str] = {}
        if not args.no_goto:
            for w in args.worlds:
                for s in args.seeds:
                    refs[goto.remote(w, args.goals, s, args.min_goal_distance_m)] = "goto"
        if not args.no_explore:
            for w in args.explore_worlds:
                for s in args.seeds:
                    for rule in args.rules:
                        refs[explore.remote(w, rule, args.explore_limit_s, s, args.finish_s)] = "explore"
        goals, runs = [], []
        pending = list(refs)
        # a stop signal ends the wait (polled twice a second): the scenarios finished so far are the suite's result
        with deferred(), tqdm(total=len(pending), desc="scenarios", file=__import__("sys").stderr) as bar:
            while pending and stop_signal() is None:
                done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
                for ref in done:
                    res = ray.get(ref)
                    (goals.extend(res) if refs[ref] == "goto" else runs.append(res))
                    bar.update(1)
    finally:
        if started:
            with deferred(insistent_raises=False):  # the local Ray's processes end with us, whatever signal comes
                ray.shutdown()
    return goals, runs


def write_csv(rows: list[dict], columns: list[str], path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (json.dumps(r[k]) if isinstance(r.get(k), (list, tuple)) else r.get(k)) for k in columns})


def summary(goals: list[dict], runs: list[dict]) -> dict:
    import numpy as np

    ok = [g for g in goals if g["success"]]
    ratios = [g["path_ratio"] for g in ok if g["path_ratio"]]
    return {
        "goals": len(goals), "success_rate": len(ok) / len(goals) if goals else None,
        "collisions": int(sum(g["collisions"] for g in goals)),
        "path_ratio_mean": float(np.mean(ratios)) if ratios else None,
        "time_ratio_mean": float(np.mean([g["time_ratio"] for g in ok if g["time_ratio"]])) if ok else None,
        "failures": [{k: g[k] for k in ("world", "seed", "goal", "reason")} for g in goals if not g["success"]],
        "exploration": [{k: r[k] for k in EXPLORE_COLUMNS} for r in runs],
    }


def write_plot(goals: list[dict], runs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    worlds = sorted({g["world"] for g in goals})
    for i, w in enumerate(worlds):
        rs = [g["path_ratio"] or float("nan") for g in goals if g["world"] == w]
        ok = [g["success"] for g in goals if g["world"] == w]
        a.scatter([i] * len(rs), rs, c=["tab:green" if o else "tab:red" for o in ok], alpha=0.7)
    a.axhline(1.2, color="grey", ls="--", lw=1)
    a.set_xticks(range(len(worlds)), worlds)
    a.set_ylabel("path walked / shortest path")
    a.set_title("goals (red: failed)")
    for r in runs:
        cv = r.get("coverage_vs_time") or []
        if cv:
            t, c = zip(*cv)
            b.plot(t, c, label=f"{r['rule']} {r['world']} s{r['seed']}")
    b.axhline(0.95, color="grey", ls="--", lw=1)
    b.set_xlabel("sim time [s]")
    b.set_ylabel("reachable free area mapped")
    b.set_title("exploration")
    if runs:
        b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    from spider.cli.sweep import on_loopback

    validate(args)  # before Ray starts (a Ray left waiting on zero CPUs hangs and outlives a kill)
    if on_loopback(args.address):
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import matplotlib  # noqa: F401
        import ray  # noqa: F401
    except ImportError as exc:
        raise ConfigError(f"spider eval needs the [scale] extra (ray, matplotlib): pip install 'spider-twin[scale]' ({exc.name} missing)") from exc
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("RAY_raylet_start_wait_time_s", "120")  # a busy machine starts the raylet slowly
    args.out.mkdir(parents=True, exist_ok=True)
    goals, runs = run_suite(args)
    from spider.robot.lifecycle import deferred, stop_signal

    with deferred():  # a stop signal from now on does not cost the outputs
        write_csv(goals, GOAL_COLUMNS, args.out / "goals.csv")
        write_csv(runs, EXPLORE_COLUMNS, args.out / "explore.csv")
        s = summary(goals, runs)
        s["interrupted"] = stop_signal()  # the signal that ended the suite early ('SIGTERM', ...), or null
        (args.out / "summary.json").write_text(json.dumps(s, indent=2) + "\n")
        write_plot(goals, runs, args.out / "eval.png")
    rate = "n/a" if s["success_rate"] is None else f"{100 * s['success_rate']:.0f} %"
    print(f"{len(goals)} goals: success {rate}, collisions {s['collisions']}; {len(runs)} exploration runs -> "
          f"{args.out}/goals.csv, explore.csv, summary.json, eval.png")
    return 0
