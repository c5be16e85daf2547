"""SLAM stress suite: generated buildings walked in the twin, scored by ATE and map precision/recall; one JSON.

Buildings come from spider_sim.worlds.buildings.generate(seed) (rings of corridors around 20..60 m blocks
with repeated identical doors, two blocks with a shared corridor, a long featureless corridor, a
large hall with pillars), each with a route that closes loops. Every building is walked with the
real drift (drift x1) and with three times it (x3), by default in the kinematic mode (body moved
along the route, the sim lidar casting in the same MuJoCo scene, odometry from the gait drift
model; spider_eval/stress.py); ``--gait N`` also walks the first N buildings with the real gait
(MuJoCo physics, the gait's own odometry), on the first ``--gait-route-m`` metres of their route.
Walks run in parallel on Ray (a local Ray, or ``--address`` for a cluster, as spider sweep does),
with a progress bar on stderr. The sim part of each kinematic walk is cached under ``--cache-dir``
(keyed by every input that makes it, spider_eval/walk_cache.py; x3 reuses x1's) and only SLAM re-runs;
``--no-cache`` walks again. Prints one JSON object: per-walk rows and the summary (share of
buildings with ATE <= 5 cm at the real drift, goal >= 95 %; map precision >= 0.95 on every one).
Writes a PNG of a few maps with their trajectories (``--figure``) and, with ``--worlds DIR``, the
buildings as world YAML + PGM.

  .venv/bin/python scripts/bench_slam_stress.py                          # 50 buildings, x1 and x3, kinematic
  .venv/bin/python scripts/bench_slam_stress.py --buildings 8 --gait 2 --num-cpus 2
  .venv/bin/python scripts/bench_slam_stress.py --address ray://head:10001
  .venv/bin/python scripts/bench_slam_stress.py --calibrate              # measure the gait's drift (real walk)
  .venv/bin/python scripts/bench_slam_stress.py --kind corridor --drift 1  # iterate: only SLAM re-runs on cached walks
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ATE_GOAL_M = 0.05
PRECISION_GOAL = 0.95
SHARE_GOAL = 0.95


def walk(seed: int, mode: str, drift_scale: float, keep_map: bool, gait_route_m: float | None,
         cache_dir: str | None = None) -> dict:
    """One walk of building ``seed`` -> its row (the map and trajectories only when keep_map).

    Kinematic walks: the sim part (scans, truth, drift draws) comes from cache_dir when it holds this
    walk's record for the same inputs (spider_eval/walk_cache.py), else it is walked and stored; None: no cache.
    """
    sys.path.insert(0, str(ROOT))
    os.environ.setdefault("MUJOCO_GL", "egl")
    from spider_sim.worlds.buildings import clip_route, generate
    from spider_eval.stress import gait_walk, replay_kinematic
    from spider_eval.walk_cache import cached_record

    b = generate(seed)
    try:
        if mode == "gait":
            if gait_route_m is not None:
                b.route = clip_route(b.route, gait_route_m)
            row = gait_walk(b, seed=seed, drift_scale=drift_scale)
        else:
            rec, hit = cached_record(b, seed, None if cache_dir is None else Path(cache_dir), speed_mps=0.15,
                                     turn_rate_rps=0.5, dt_s=0.02, max_route_m=None, still_s=1.0)
            row = replay_kinematic(b, rec, drift_scale)
            row["record_cached"] = hit
    except Exception as exc:  # noqa: BLE001  (a failed walk is a row, not a lost suite)
        return {"building": b.name, "kind": b.kind, "seed": seed, "mode": mode, "drift_scale": drift_scale, "error": repr(exc)}
    if keep_map:
        m = row["_map"]
        row["_figure"] = {"data": m.data, "origin": m.origin, "resolution": m.resolution, "poses": row["_poses"],
                          "truth": row["_truth"]}
    return {k: v for k, v in row.items() if not k.startswith("_") or k == "_figure"}


def _stats(sel: list[dict]) -> dict:
    """Scores of the valid walks of one group (neither failed nor collided)."""
    ate = [r["ate_m"] for r in sel]
    prec = [r["map_precision"] for r in sel]
    return {
        "walks": len(sel),
        "share_ate_le_5cm": sum(a <= ATE_GOAL_M for a in ate) / len(sel) if sel else None,
        "share_precision_ge_095": sum(p >= PRECISION_GOAL for p in prec) / len(sel) if sel else None,
        "ate_median_m": _median(ate) if sel else None, "ate_p90_m": _quantile(ate, 0.9) if sel else None,
        "ate_max_m": max(ate) if sel else None,
        "precision_min": min(prec) if sel else None, "precision_median": _median(prec) if sel else None,
        "recall_min": min(r["map_recall"] for r in sel) if sel else None,
        "recall_median": _median([r["map_recall"] for r in sel]) if sel else None,
        "odometry_ate_median_m": _median([r["odometry_ate_m"] for r in sel]) if sel else None,
        "over_5cm": [f"{r['building']} {100 * r['ate_m']:.1f} cm" for r in sel if r["ate_m"] > ATE_GOAL_M],
        "precision_below_095": [f"{r['building']} {r['map_precision']:.3f}" for r in sel if r["map_precision"] < PRECISION_GOAL],
    }


def summary(rows: list[dict]) -> dict:
    """Per mode and drift scale: the valid walks' scores, overall and per building kind.

    A walk that raised (``failed``) or touched a wall (``collided``: the route was infeasible, no test
    of SLAM) is counted apart and left out of the shares.
    """
    out = {}
    for mode in sorted({r["mode"] for r in rows}):
        for k in sorted({r["drift_scale"] for r in rows if r["mode"] == mode}):
            sel = [r for r in rows if r["mode"] == mode and r["drift_scale"] == k]
            failed = [r for r in sel if "error" in r]
            collided = [r for r in sel if "error" not in r and r.get("collided")]
            ok = [r for r in sel if "error" not in r and not r.get("collided")]
            out[f"{mode}_x{k:g}"] = {
                **_stats(ok), "failed": [f"{r['building']}: {r['error']}" for r in failed],
                "collided": [f"{r['building']} clearance {r['clearance_m']:.2f} m, {r['wall_contacts']} contact ticks"
                             for r in collided],
                "by_kind": {kind: _stats([r for r in ok if r["kind"] == kind]) for kind in sorted({r["kind"] for r in ok})},
            }
    real = out.get("kinematic_x1") or out.get("gait_x1")
    if real:
        out["goals"] = {"share_ate_le_5cm_at_real_drift": real["share_ate_le_5cm"], "share_goal": SHARE_GOAL,
                        "met_ate": bool(real["share_ate_le_5cm"] is not None and real["share_ate_le_5cm"] >= SHARE_GOAL),
                        "met_precision_every_building": bool(real["share_precision_ge_095"] == 1.0),
                        "invalid_walks": len(real["failed"]) + len(real["collided"])}
    return out


def _quantile(v: list[float], q: float) -> float:
    import numpy as np

    return float(np.quantile(v, q))


def _median(v: list[float]) -> float:
    import numpy as np

    return float(np.median(v))


def write_figure(rows: list[dict], path: Path) -> None:
    """A row of SLAM maps with the true (black) and SLAM (red) trajectories."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    figs = [r for r in rows if "_figure" in r]
    if not figs:
        return
    n = len(figs)
    cols = min(n, 4)
    nrows = (n + cols - 1) // cols
    fig, axes = plt.subplots(nrows, cols, figsize=(4.5 * cols, 4.2 * nrows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, r in zip(axes.ravel(), figs):
        f = r["_figure"]
        d = f["data"]
        img = np.full(d.shape, 0.75)
        img[(d >= 0) & (d <= 25)] = 1.0
        img[d >= 65] = 0.0
        h, w = d.shape
        ox, oy, res = f["origin"][0], f["origin"][1], f["resolution"]
        ax.imshow(img, origin="lower", cmap="gray", vmin=0, vmax=1, extent=[ox, ox + w * res, oy, oy + h * res])
        ax.plot(f["truth"][:, 0], f["truth"][:, 1], "k-", lw=0.8, label="truth")
        ax.plot(f["poses"][:, 0], f["poses"][:, 1], "r-", lw=0.8, label="SLAM")
        ax.set_title(f"{r['building']} ({r['mode']}, drift x{r['drift_scale']:g})\nATE {100 * r['ate_m']:.1f} cm, "
                     f"precision {r['map_precision']:.3f}, recall {r['map_recall']:.2f}", fontsize=9)
        ax.set_aspect("equal")
        ax.axis("on")
        ax.tick_params(labelsize=7)
    axes.ravel()[0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def calibrate(seed: int, route_m: float | None, building: str = "small-ring") -> dict:
    """Gait walk(s) of the CI building: the odometry's per-walk biases and noise (GaitDrift's fields)."""
    import numpy as np

    import se2
    from spider_sim.worlds.buildings import clip_route, small_corridor, small_ring
    from spider_eval.stress import gait_walk

    b = small_ring(seed) if building == "small-ring" else small_corridor()
    if route_m:
        b.route = clip_route(b.route, route_m)
    row = gait_walk(b, seed=seed, progress=True)
    truth, odom = row["_truth"], row["_odom"]
    inc_t = se2.relative(truth[:-1], truth[1:])
    inc_o = se2.relative(odom[:-1], odom[1:])
    dist = np.hypot(inc_t[:, 0], inc_t[:, 1])
    walking = dist > 1e-3
    scale = float(np.sum(inc_o[walking, 0] * inc_t[walking, 0]) / np.sum(inc_t[walking, 0] ** 2) - 1)
    lateral = float(np.sum(inc_o[walking, 1] - inc_t[walking, 1]) / np.sum(np.abs(inc_t[walking, 0])))
    turning = np.abs(inc_t[:, 2]) > 1e-3
    turn_scale = float(np.sum(inc_o[turning, 2] * inc_t[turning, 2]) / max(np.sum(inc_t[turning, 2] ** 2), 1e-12) - 1)
    straight = walking & ~turning
    yaw_per_m = float(np.sum(inc_o[straight, 2] - inc_t[straight, 2]) / max(np.sum(dist[straight]), 1e-9))
    res_xy = inc_o[walking, 0] - inc_t[walking, 0] * (1 + scale)
    res_yaw = inc_o[straight, 2] - inc_t[straight, 2] - yaw_per_m * dist[straight]

    def per_sqrt_m(res: np.ndarray, d: np.ndarray, window_m: float = 1.0) -> float:
        """Std of the residual summed over window_m of walking, per sqrt(m): what accumulates (the body's
        sway within a gait cycle makes per-scan residuals large, and averages out over a cycle)."""
        cs, cd = np.cumsum(res), np.cumsum(d)
        idx = np.searchsorted(cd, np.arange(0.0, cd[-1], window_m))
        return float(np.std(np.diff(cs[idx])) / np.sqrt(window_m)) if len(idx) > 2 else float("nan")

    return {"building": b.name, "walked_m": row["walked_m"], "odometry_ate_m": row["odometry_ate_m"], "slam_ate_m": row["ate_m"],
            "scale": scale, "lateral_per_m": lateral, "turn_scale": turn_scale, "yaw_per_m_rad": yaw_per_m,
            "noise_xy_per_sqrt_m": per_sqrt_m(res_xy, dist[walking]),
            "noise_yaw_per_sqrt_m": per_sqrt_m(res_yaw, dist[straight]),
            "noise_xy_per_scan_per_sqrt_m": float(np.std(res_xy / np.sqrt(dist[walking])))}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--buildings", type=int, default=50, help="generated buildings, seeds seed0 .. seed0 + N - 1 (default 50)")
    p.add_argument("--seed0", type=int, default=0)
    p.add_argument("--kind", default=None, help="only the buildings of this kind among the seeds (ring, blocks, corridor, hall)")
    p.add_argument("--drift", type=float, nargs="+", default=[1.0, 3.0], help="drift scales to walk with (default 1 3)")
    p.add_argument("--gait", type=int, default=0, help="also walk the first N buildings with the real gait (slow)")
    p.add_argument("--gait-route-m", type=float, default=40.0, help="route metres of each real-gait walk (default 40)")
    p.add_argument("--address", default=None, help="Ray cluster to join (e.g. auto, ray://HOST:10001); default: a local Ray")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    p.add_argument("--figure", type=Path, default=ROOT / "docs" / "slam_stress.png", help="PNG of a few maps")
    p.add_argument("--figure-walks", type=int, default=4, help="walks shown in the figure (the first buildings, drift x1)")
    p.add_argument("--worlds", type=Path, default=None, help="also write the buildings as world YAML + PGM here")
    p.add_argument("--rows", type=Path, default=None, help="also append each finished walk's row to this JSON-lines file")
    p.add_argument("--cache-dir", type=Path, default=ROOT / ".cache" / "slam_stress",
                   help="kinematic walks' sim part (scans, truth, drift draws) cached here, keyed by every input that "
                        "makes it (spider_eval/walk_cache.py); SLAM always re-runs (default .cache/slam_stress)")
    p.add_argument("--no-cache", action="store_true", help="walk every building again and store nothing")
    p.add_argument("--calibrate", action="store_true", help="measure the gait's odometry drift on the CI building and exit")
    p.add_argument("--calibrate-building", default="small-ring", choices=("small-ring", "small-corridor"),
                   help="the building --calibrate walks (default small-ring)")
    args = p.parse_args()
    if args.buildings < 1:
        p.error("--buildings must be >= 1")
    from spider_sim.worlds.buildings import KINDS

    if args.kind is not None and args.kind not in KINDS:
        p.error(f"--kind must be one of {', '.join(KINDS)}")
    if args.calibrate:
        print(json.dumps(calibrate(args.seed0, None, args.calibrate_building), indent=2))
        return 0
    from tqdm import tqdm

    if args.worlds is not None:
        from spider_sim.worlds.buildings import generate, write_world

        for s in range(args.seed0, args.seed0 + args.buildings):
            write_world(generate(s), args.worlds)
    from spider_sim.worlds.buildings import KINDS

    seeds = [s for s in range(args.seed0, args.seed0 + args.buildings) if args.kind is None or KINDS[s % len(KINDS)] == args.kind]
    # the first drift scale (the real drift: the bar) of every building first, so a cut run still has it
    cache = None if args.no_cache else str(args.cache_dir)
    jobs = [(s, "kinematic", k, i < args.figure_walks and k == args.drift[0], None, cache)
            for k in args.drift for i, s in enumerate(seeds)]
    jobs += [(s, "gait", k, False, args.gait_route_m, None) for k in args.drift for s in seeds[: args.gait]]
    import ray

    if args.address is None or args.address.startswith(("127.", "localhost")):
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    t0 = time.perf_counter()
    started = not ray.is_initialized()
    if started:
        for attempt in range(3):  # a loaded machine can miss Ray's fixed 30 s start-up wait: try again
            try:
                if args.address:
                    ray.init(address=args.address, log_to_driver=False, runtime_env={"env_vars": {"PYTHONPATH": str(ROOT)}})
                else:
                    ray.init(address="local", num_cpus=args.num_cpus, include_dashboard=False, log_to_driver=False,
                             runtime_env={"env_vars": {"PYTHONPATH": str(ROOT)}})
                break
            except Exception as exc:  # noqa: BLE001  (Ray raises a bare Exception on a start-up timeout)
                print(f"ray.init failed ({exc}); attempt {attempt + 1} of 3", file=sys.stderr)
                ray.shutdown()
                if attempt == 2:
                    raise
    rows = []
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(walk)
        pending = [remote.remote(*j) for j in jobs]
        with tqdm(total=len(pending), desc="stress walks", unit="walk", file=sys.stderr) as bar:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                row = ray.get(done[0])
                rows.append(row)
                if "_figure" in row:  # re-drawn as maps arrive: a cut run still leaves its figure
                    write_figure(sorted(rows, key=lambda r: (r["seed"], r["mode"], r["drift_scale"])), args.figure)
                if args.rows is not None:
                    from spider.session.outputs import json_text

                    with open(args.rows, "a") as f:
                        f.write(json_text({k: v for k, v in row.items() if k != "_figure"}, indent=None) + "\n")
                bar.set_postfix_str(f"{row['building']} {row['mode']} x{row['drift_scale']:g} "
                                    + (f"ATE {100 * row['ate_m']:.1f} cm" if "ate_m" in row else "failed"))
                bar.update(1)
    finally:
        if started:
            ray.shutdown()
    rows.sort(key=lambda r: (r["seed"], r["mode"], r["drift_scale"]))
    write_figure(rows, args.figure)
    for r in rows:
        r.pop("_figure", None)
    import numpy as np

    result = {
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(), "load_avg_1min": os.getloadavg()[0],
                    "python": platform.python_version(), "numpy": np.__version__},
        "args": {"buildings": args.buildings, "seed0": args.seed0, "kind": args.kind, "drift": args.drift, "gait": args.gait,
                 "gait_route_m": args.gait_route_m, "address": args.address,
                 "cache_dir": cache},
        "wall_s": round(time.perf_counter() - t0, 1),
        "summary": summary(rows),
        "walks": rows,
        "figure": str(args.figure),
    }
    from spider.session.outputs import json_text

    print(json_text(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
