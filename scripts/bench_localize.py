"""Benchmark localisation on saved maps (issue 13): one JSON object on stdout, progress on stderr.

Per seed (20 by default) in the built-in worlds (office, room, loop in turn), each on the twin
(SimRobot + gait engine on `spider run`'s ControlLoop, the world's built-in route; spider_eval/loc_harness.py):
  tracking   from the true pose, on the map a mapping run saved (one mapping run per world,
             seed 1000): ATE [m], yaw RMS [deg]; ours, ours + scan-to-map refinement (distance-field
             Gauss-Newton), Nav2 AMCL defaults, all three on the same scans
  global     from a uniform spread over the world's map: success = within 0.2 m / 5 deg and staying
             there within 30 s; time to converge
  kidnapped  tracking, then at 12 s the twin is teleported 5 m to a pose from which the rest of the
             route keeps 0.45 m from the walls (where no such pose exists, the loop world's corridors: the
             longest 20 / 10 / 5 s of it, and the twin stands once that part is walked); success = back
             within 0.2 m / 5 deg, staying so to the end, within 30 s
Then the cost of one filter update at the maximum particle count (wall and thread CPU time,
median of 50 on a spread cloud), and the Intel log: localise (from the origin) against the map
that the SLAM engine builds from the same log, relations error beside SLAM's own (ours: the CARMEN
preset, refinement fused over scans; ours_unfused: each scan's map match as is; no refinement; Nav2).
  .venv/bin/python scripts/bench_localize.py                    # 20 seeds, 2 worker processes
  .venv/bin/python scripts/bench_localize.py --seeds 3 --no-intel
  .venv/bin/python scripts/bench_localize.py --only cost        # the update cost alone (or --only intel)
  BENCH_KIDNAP_RULE=ahead3m .venv/bin/python scripts/bench_localize.py --kidnapped-only   # the first version's kidnap rule
Datasets: SPIDER_DATASETS (default data/datasets/ in the repository) holds intel.log.gz + intel.relations.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
DATASETS = Path(os.environ.get("SPIDER_DATASETS", REPO / "data" / "datasets"))  # the lead switches this when the copy lands
WORLDS = ("office", "room", "loop")
ROUTES = {"office": "office_loop", "room": "room_loop", "loop": "loop_corridor"}
TRACK_S, GLOBAL_S, KIDNAP_AT_S, RECOVER_S = 40.0, 35.0, 12.0, 35.0
TOL_M, TOL_RAD = 0.2, np.deg2rad(5.0)


class Tee:
    """Several estimators on the same scans (the first one's pose is 'latest')."""

    def __init__(self, *runners) -> None:  # noqa: ANN002
        self.runners = runners

    @property
    def latest(self):  # noqa: ANN201
        return self.runners[0].latest

    def submit(self, event) -> None:  # noqa: ANN001
        for r in self.runners:
            r.submit(event)


def _errors(runner, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # noqa: ANN001
    import se2

    stamps, poses = runner.trajectory()
    d = se2.relative(truth, poses)
    return stamps, np.hypot(d[:, 0], d[:, 1]), np.abs(d[:, 2])


def _converged_after(stamps: np.ndarray, pos: np.ndarray, yaw: np.ndarray, t0: float) -> float | None:
    """Seconds after t0 from which the estimate stays within tolerance to the end (None: never)."""
    ok = (pos <= TOL_M) & (yaw <= TOL_RAD)
    after = stamps >= t0
    if not after.any() or not ok[after][-1]:
        return None
    bad = np.nonzero(after & ~ok)[0]
    first = bad[-1] + 1 if len(bad) else int(np.nonzero(after)[0][0])
    return float(stamps[first] - t0)


def mapping_run(world: str) -> str:
    """The map a short mapping run saves (SLAM on the twin over the route's first TRACK_S s) -> YAML path."""
    from spider_eval.loc_harness import drive, make_twin, route_command
    from slam import SlamConfig, SlamEngine
    from slam.map_io import write_map

    robot, engine, spawn = make_twin(world, seed=1000)

    class Mapper:
        latest = None

        def __init__(self) -> None:
            self.engine = SlamEngine(SlamConfig.for_lidar_360(), initial_pose=spawn)

        def submit(self, ev) -> None:  # noqa: ANN001
            self.latest = self.engine.add_scan(ev.scan, odom_pose=ev.odom, odom_cov=ev.odom_cov)

    m = Mapper()
    drive(robot, engine, spawn, m, route_command(ROUTES[world]), TRACK_S)
    m.engine.finish()
    out = Path(os.environ.get("BENCH_TMP", "/tmp")) / f"bench_localize_{os.getpid()}_{world}" / "map.yaml"
    return str(write_map(out, m.engine.occupancy_map(0.05)))


def route_ahead(engine, command, t_from: float, t_to: float, every_s: float = 0.1) -> np.ndarray:  # noqa: ANN001
    """Where the rest of the route walks, relative to the pose at ``t_from``: a copy of the gait engine
    stepped through the route's commands (its odometry, no physics), every ``every_s`` (M, 3)."""
    import copy

    import se2
    from spider_eval.loc_harness import DT

    ghost = copy.deepcopy(engine)
    start = ghost.odometry()[0].copy()
    out, n, every = [], int(round((t_to - t_from) / DT)), max(1, int(round(every_s / DT)))
    for k in range(n):
        ghost.step(command(t_from + k * DT), DT)
        if k % every == 0:
            out.append(se2.relative(start, ghost.odometry()[0]))
    return np.asarray(out).reshape(-1, 3)


def kidnap_target(grid, pose: np.ndarray, rng: np.random.Generator, ahead: np.ndarray, jump_m: float = 5.0,
                  clearance_m: float = 0.45) -> np.ndarray:  # noqa: ANN001
    """A pose jump_m from ``pose`` (random direction and heading) from which the rest of the route
    (``ahead``: (M, 3) relative poses, route_ahead) keeps ``clearance_m`` from the walls. A twin that
    walks into a wall after the kidnapping, its gait odometry saying it walks on, is another experiment
    than the kidnapping (measured: most failures of a rule that only looked 3 m ahead)."""
    from scipy import ndimage

    import se2

    clearance = ndimage.distance_transform_edt(grid.data == 0) * grid.resolution
    h, w = grid.shape
    path = ahead[:, :2]
    best, best_clear = None, -1.0
    for _ in range(3000):
        a, yaw = rng.uniform(-np.pi, np.pi, 2)
        target = np.array([pose[0] + jump_m * np.cos(a), pose[1] + jump_m * np.sin(a), yaw])
        xy = se2.compose(target, np.column_stack([path, np.zeros(len(path))]))[:, :2] if len(path) else target[None, :2]
        rc = grid.world_to_cell(np.vstack([target[None, :2], xy]))
        ok = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
        if not ok.all():
            continue
        c = float(clearance[rc[:, 0], rc[:, 1]].min())
        if c >= clearance_m:
            return target
        if c > best_clear:
            best, best_clear = target, c
    return None


def kidnap_pose(grid, pose: np.ndarray, rng: np.random.Generator, ahead: np.ndarray, every_s: float = 0.1) -> tuple[np.ndarray, float]:  # noqa: ANN001
    """kidnap_target with the whole rest of the route clear or, where it fits nowhere (the loop world's
    corridors), the longest of 20 / 10 / 5 / 0 s of it: (pose, seconds of route that are clear)."""
    for horizon_s in (len(ahead) * every_s, 20.0, 10.0, 5.0, 0.0):
        target = kidnap_target(grid, pose, rng, ahead[: int(horizon_s / every_s) + 1])
        if target is not None:
            return target, horizon_s
    raise RuntimeError(f"no free pose 5 m away from {pose}")


def seed_task(args: tuple[int, str, str]) -> dict:
    """Tracking, global localisation and kidnapping for one seed in one world (map_yaml None: kidnapping only)."""
    seed, world, map_yaml = args
    if map_yaml is None:
        return kidnap_only(seed, world)
    from localization import AmclConfig, load_map
    from spider_eval.loc_harness import drive, make_twin, route_command
    from spider.estimators.localization_runner import InStepLocalization
    from spider.paths import WORLDS_DIR

    ours, nav2 = AmclConfig(), AmclConfig.nav2_defaults()
    out: dict = {"seed": seed, "world": world}
    # tracking on the saved map
    saved = load_map(map_yaml)
    robot, engine, spawn = make_twin(world, seed=seed)
    runs = {"ours": InStepLocalization(saved, ours, spawn, seed=seed),
            "ours_refined": InStepLocalization(saved, ours.with_(refine=True), spawn, seed=seed),
            "nav2": InStepLocalization(saved, nav2, spawn, seed=seed)}
    d = drive(robot, engine, spawn, Tee(*runs.values()), route_command(ROUTES[world]), TRACK_S)
    truth = np.asarray(d.truth)
    out["tracking"] = {}
    for name, r in runs.items():
        _, pos, yaw = _errors(r, truth)
        out["tracking"][name] = {"ate_m": float(np.sqrt(np.mean(pos**2))), "yaw_rms_deg": float(np.degrees(np.sqrt(np.mean(yaw**2)))),
                                 "max_m": float(pos.max())}
    # global localisation on the world's map
    grid = load_map(WORLDS_DIR / f"{world}.yaml")
    robot, engine, spawn = make_twin(world, seed=seed)
    runs = {"ours": InStepLocalization(grid, ours, None, seed=seed), "nav2": InStepLocalization(grid, nav2, None, seed=seed)}
    d = drive(robot, engine, spawn, Tee(*runs.values()), route_command(ROUTES[world]), GLOBAL_S)
    truth = np.asarray(d.truth)
    out["global"] = {}
    for name, r in runs.items():
        stamps, pos, yaw = _errors(r, truth)
        t = _converged_after(stamps, pos, yaw, stamps[0])
        out["global"][name] = {"converged_s": t, "success": t is not None and t <= 30.0}
    out["kidnapped"] = kidnap_only(seed, world)["kidnapped"]
    return out


def kidnap_only(seed: int, world: str) -> dict:
    """Tracking from the spawn, a 5 m teleport at KIDNAP_AT_S, recovery (ours and Nav2's defaults)."""
    from localization import AmclConfig, load_map
    from spider_eval.loc_harness import drive, make_twin, route_command
    from spider.estimators.localization_runner import InStepLocalization
    from spider.paths import WORLDS_DIR

    ours, nav2 = AmclConfig(), AmclConfig.nav2_defaults()
    out: dict = {"seed": seed, "world": world}
    grid = load_map(WORLDS_DIR / f"{world}.yaml")
    robot, engine, spawn = make_twin(world, seed=seed)
    rng = np.random.default_rng(seed)
    runs = {"ours": InStepLocalization(grid, ours, spawn, seed=seed), "nav2": InStepLocalization(grid, nav2, spawn, seed=seed)}

    from gait.commands import Stop

    route = route_command(ROUTES[world])
    clear: dict = {}

    def command(t: float):  # noqa: ANN202
        """The route, and Stop once the rest of it would walk into a wall (the twin stands there)."""
        return Stop() if t >= clear.get("stop_at", np.inf) else route(t)

    def carry_away() -> None:
        if os.environ.get("BENCH_KIDNAP_RULE") == "ahead3m":  # the older rule: 3 m straight ahead clear
            ahead = np.column_stack([np.arange(0.0, 3.01, 0.1), np.zeros(31), np.zeros(31)])
            target, clear["route_clear_s"] = kidnap_target(grid, np.array(robot.true_pose()), rng, ahead), 0.0
            robot.teleport(*target)
            return
        ahead = route_ahead(engine, route, KIDNAP_AT_S, KIDNAP_AT_S + RECOVER_S)
        target, clear["route_clear_s"] = kidnap_pose(grid, np.array(robot.true_pose()), rng, ahead)
        if clear["route_clear_s"] < RECOVER_S - 0.5:
            clear["stop_at"] = KIDNAP_AT_S + clear["route_clear_s"]
        robot.teleport(*target)

    d = drive(robot, engine, spawn, Tee(*runs.values()), command, KIDNAP_AT_S + RECOVER_S, events={KIDNAP_AT_S: carry_away})
    truth = np.asarray(d.truth)
    out["kidnapped"] = {"route_clear_s": clear.get("route_clear_s")}
    for name, r in runs.items():
        stamps, pos, yaw = _errors(r, truth)
        t = _converged_after(stamps, pos, yaw, KIDNAP_AT_S + 0.2)
        out["kidnapped"][name] = {"recovered_s": t, "success": t is not None and t <= 30.0}
    return out


def update_cost(config, n_repeats: int = 200) -> dict:  # noqa: ANN001
    """Thread CPU time of one full filter update (Amcl.add_scan: motion, likelihood of max_beams, cluster,
    lost check, KLD resample) at max_particles (the KLD maximum) on a spread cloud, median and p95 of
    n_repeats; apart from it the rare updates with global_particles: the lost detector's relocalisation
    (uniform spread beside the cloud, weighed, clustered, resampled) and the first update after a
    global start (global_localization, then add_scan)."""
    from localization import Amcl, load_map
    from localization.likelihood_field import subsample_beams
    from spider.paths import WORLDS_DIR

    grid = load_map(WORLDS_DIR / "office.yaml")
    amcl = Amcl(grid, config.with_(update_min_d=0.0, update_min_a=0.0, resample_ess_ratio=1.01, lost_after_s=0.0), seed=0)
    angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    pts = np.stack([np.cos(angles), np.sin(angles)], axis=1) * np.linspace(1.0, 6.0, 360)[:, None]
    wall, cpu, counts = [], [], []
    odom = np.zeros(3)
    for k in range(n_repeats + 5):
        amcl.pf.init_gaussian(np.array([8.0, 5.0, 0.0]), np.diag([4.0, 4.0, 3.0]), config.max_particles)  # spread: KLD keeps max
        odom = odom + np.array([0.05, 0.0, 0.01])
        t0, c0 = time.perf_counter(), time.thread_time()
        amcl.add_scan(float(k), pts, odom)
        w, c = time.perf_counter() - t0, time.thread_time() - c0
        if k >= 5:
            wall.append(w)
            cpu.append(c)
            counts.append(len(amcl.pf.particles))
    first = []  # the first update after a global start: global_particles uniform, moved, weighed, clustered, resampled
    for k in range(6):
        amcl.global_localization(odom)
        odom = odom + np.array([0.05, 0.0, 0.01])
        c0 = time.thread_time()
        amcl.add_scan(float(k), pts, odom)
        if k >= 1:
            first.append(time.thread_time() - c0)
    reloc = []
    beams = subsample_beams(pts, config.max_beams)
    for k in range(6):
        amcl.set_pose(np.array([8.0, 5.0, 0.0]))
        c0 = time.thread_time()
        amcl.pf.add_uniform(config.global_particles)
        amcl.pf.weigh(amcl.field.log_likelihood(amcl.pf.particles, beams), len(beams), amcl.field.best)
        amcl.pf.best_cluster()
        amcl.pf.maybe_resample()
        if k >= 1:
            reloc.append(time.thread_time() - c0)
    return {"particles": int(config.max_particles), "beams": int(config.max_beams), "wall_ms_median": 1e3 * float(np.median(wall)),
            "wall_ms_p95": 1e3 * float(np.percentile(wall, 95)), "cpu_ms_median": 1e3 * float(np.median(cpu)),
            "cpu_ms_p95": 1e3 * float(np.percentile(cpu, 95)), "particles_after_resample": int(np.median(counts)),
            "relocalization_cpu_ms": 1e3 * float(np.median(reloc)), "relocalization_cpu_ms_max": 1e3 * float(np.max(reloc)),
            "relocalization_particles": int(config.global_particles), "global_first_update_cpu_ms": 1e3 * float(np.median(first)),
            "load_avg": os.getloadavg()}


def intel_task(_: object = None) -> dict:
    """SLAM's map of the Intel log, then localisation on it (ours and Nav2's defaults): relations errors."""
    from localization import AmclConfig
    from slam import evaluation
    from spider.cli.localize import CARMEN_MAX_RANGE_M
    from spider.estimators.localization_runner import localize_scans
    from spider.session.metrics import localization_metrics
    from slam.logs import load_scans, replay

    log, rel = DATASETS / "intel.log.gz", DATASETS / "intel.relations"
    if not log.is_file():
        return {"skipped": f"{log} not found (set SPIDER_DATASETS)"}
    kind, scans, start = load_scans(log)
    relations = evaluation.read_relations(rel)
    engine, timing = replay(kind, scans, start, progress=None)
    s_stamps, s_poses = engine.trajectory()
    grid = engine.occupancy_map(0.05)
    out = {"scans": len(scans), "slam": evaluation.relations_error(s_stamps, s_poses, *relations), "slam_wall_s": timing["wall_s"]}
    carmen = {"laser_min_range": 0.1, "laser_max_range": CARMEN_MAX_RANGE_M}
    for name, cfg in (("ours", AmclConfig.for_carmen()), ("ours_unfused", AmclConfig.for_carmen().with_(refine_fuse=False)),
                      ("ours_no_refinement", AmclConfig(**carmen)),
                      ("nav2", AmclConfig.nav2_defaults().with_(**carmen))):
        runner, m = localize_scans(scans, grid, cfg, start, seed=0)
        m.update(localization_metrics(runner, *runner.trajectory()))
        stamps, poses = runner.trajectory()
        out[name] = {**evaluation.relations_error(stamps, poses, *relations), "wall_s": m["wall_s"],
                     "realtime_factor": m["realtime_factor"], "particles": m["particles"], "update_ms": m["update_ms"]}
    out["ratio_ours_to_slam"] = out["ours"]["trans_mean"] / out["slam"]["trans_mean"]
    out["goal_ratio"] = 1.5
    return out


def _summary(values: list[float]) -> dict:
    v = np.asarray([x for x in values if x is not None], dtype=float)
    if not len(v):
        return {"count": 0}
    return {"mean": float(v.mean()), "median": float(np.median(v)), "max": float(v.max()), "count": int(len(v))}


def main() -> int:
    from tqdm import tqdm

    from localization import AmclConfig

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--workers", type=int, default=2, help="worker processes (the machine has 2 shared cores)")
    p.add_argument("--no-intel", action="store_true")
    p.add_argument("--kidnapped-only", action="store_true", help="only the kidnapped-robot runs")
    p.add_argument("--only", choices=("cost", "intel"), default=None,
                   help="only the update cost (seconds) or only the Intel log (about 10 min at load 2)")
    args = p.parse_args()
    t_start = time.perf_counter()
    if args.only is not None:
        if args.only == "cost":
            result = {"update_cost": {"ours": update_cost(AmclConfig()), "nav2": update_cost(AmclConfig.nav2_defaults())},
                      "update_cost_goal_ms": 5.0}
        else:
            result = {"intel": intel_task()}
        result.update(machine={"cpus": os.cpu_count(), "python": platform.python_version(), "load_avg": os.getloadavg()},
                      wall_s=time.perf_counter() - t_start)
        json.dump(result, sys.stdout, indent=1, default=float)
        print()
        return 0
    ctx = mp.get_context("spawn")
    if args.kidnapped_only:
        with ctx.Pool(args.workers) as pool:
            tasks = [(s, WORLDS[s % len(WORLDS)], None) for s in range(args.seeds)]
            seeds = sorted(tqdm(pool.imap_unordered(seed_task, tasks), total=len(tasks), desc="seeds", file=sys.stderr), key=lambda r: r["seed"])
        result = {"seeds": args.seeds, "kidnapped": {name: {
            "success_rate": float(np.mean([r["kidnapped"][name]["success"] for r in seeds])),
            "recovered_s": _summary([r["kidnapped"][name]["recovered_s"] for r in seeds])} for name in ("ours", "nav2")},
            "kidnapped_goal": 0.9, "per_seed": seeds, "wall_s": time.perf_counter() - t_start}
        json.dump(result, sys.stdout, indent=1, default=float)
        print()
        return 0
    with ctx.Pool(args.workers) as pool:
        intel = None if args.no_intel else pool.apply_async(intel_task)
        maps = dict(zip(WORLDS, tqdm(pool.imap(mapping_run, WORLDS), total=len(WORLDS), desc="mapping runs", file=sys.stderr)))
        tasks = [(s, WORLDS[s % len(WORLDS)], maps[WORLDS[s % len(WORLDS)]]) for s in range(args.seeds)]
        seeds = list(tqdm(pool.imap_unordered(seed_task, tasks), total=len(tasks), desc="seeds", file=sys.stderr))
        intel_result = intel.get() if intel is not None else {"skipped": "--no-intel"}
    seeds.sort(key=lambda r: r["seed"])
    cost = {"ours": update_cost(AmclConfig()), "nav2": update_cost(AmclConfig.nav2_defaults())}

    def rate(section: str, name: str) -> float:
        return float(np.mean([r[section][name]["success"] for r in seeds]))

    result = {
        "seeds": args.seeds, "worlds": list(WORLDS),
        "tracking": {name: {"ate_m": _summary([r["tracking"][name]["ate_m"] for r in seeds]),
                            "yaw_rms_deg": _summary([r["tracking"][name]["yaw_rms_deg"] for r in seeds])}
                     for name in ("ours", "ours_refined", "nav2")},
        "tracking_goal_m": 0.02,
        "global": {name: {"success_rate": rate("global", name),
                          "converged_s": _summary([r["global"][name]["converged_s"] for r in seeds])} for name in ("ours", "nav2")},
        "global_goal": 0.95,
        "kidnapped": {name: {"success_rate": rate("kidnapped", name),
                             "recovered_s": _summary([r["kidnapped"][name]["recovered_s"] for r in seeds])} for name in ("ours", "nav2")},
        "kidnapped_goal": 0.9,
        "update_cost": cost, "update_cost_goal_ms": 5.0,
        "intel": intel_result,
        "config": {"ours": AmclConfig().to_dict(), "nav2_defaults": AmclConfig.nav2_defaults().to_dict()},
        "per_seed": seeds,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "load_avg": os.getloadavg()},
        "wall_s": time.perf_counter() - t_start,
    }
    json.dump(result, sys.stdout, indent=1, default=float)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
