"""The CARMEN preset on buildings it has never seen: generated CARMEN logs, scored; one JSON object on stdout.

Each seed gives a building (spider_sim/worlds/carmen_plans.py: a ring round a 20..80 m block, an ACES-like
2 x 2 grid of blocks, a Killian-like large ring walked twice, a 60..100 m corridor there and back) and
a log of it (spider_eval/carmen_stress.py: differential drive at 0.3-1 m/s, 180 deg laser with 181 or 361
beams to 80 m, FLASER or ROBOTLASER1 with a laser offset, wheel odometry with 1-5 % distance scale error,
a turn scale error and a heading bias). SLAM runs the way ``spider slam LOG`` does (SlamConfig.for_carmen(),
slam/carmen.py reading the written file). Per log: Freiburg relations error (local + revisit relations;
revisits alone, mean and max: a corridor drawn twice fails them), ATE, map precision / recall against the
plan and the share of ghost walls (map cells > 0.3 m from any true wall), in the frame of the true start
and after the rigid motion that best fits the trajectory to the truth (``_aligned``: a map turned a
little as a whole is not a map drawn twice). A log holds if its revisit relations are within 0.1 m and at
most 2 % of its aligned map stands where no wall is. Logs run in parallel processes
(one SLAM per process, thread pools pinned to 1), progress on stderr. ``--figure`` draws the worst log's
map over its plan.

  .venv/bin/python scripts/bench_slam_carmen_stress.py --seeds 12 --workers 2
  .venv/bin/python scripts/bench_slam_carmen_stress.py --seeds 4 --kind aces --drift 3
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
REVISIT_GOAL_M = 0.10  # revisit relations: a corridor drawn twice is metres off, a closed loop centimetres
GHOST_GOAL = 0.02  # share of the map's walls that stand where no wall is


def one(seed: int, drift: float, kind: str | None, folder: str, max_route_m: float | None, keep_figure: bool) -> dict:
    """Generate, write, run and score one log (in a worker process)."""
    os.environ.update(THREAD_ENV)
    sys.path.insert(0, str(ROOT))
    from spider_eval import carmen_stress as cs
    from spider_sim.worlds.carmen_plans import plan

    t0 = time.perf_counter()
    b = plan(seed, kind)
    spec = cs.spec(seed, drift)
    spec.max_route_m = max_route_m
    made = cs.make_log(seed, folder, drift, building=b, log_spec=spec)
    gen_s = time.perf_counter() - t0
    row = cs.run_slam(made)
    row.update({"drift": drift, "generate_s": round(gen_s, 1), "wall_s": round(time.perf_counter() - t0, 1)})
    if keep_figure:
        m = row["_engine"].occupancy_map(0.05)
        row["_figure"] = {"map": m, "poses": row["_poses"], "truth": made["synthetic"].truth, "plan": b.grid,
                          "start": made["synthetic"].start, "odom": cs.se2.compose(made["synthetic"].start, made["synthetic"].odom)}
    return {k: v for k, v in row.items() if not k.startswith("_") or k == "_figure"}


def write_figure(row: dict, path: Path) -> None:
    """The map (red: occupied cells) over the plan (grey walls), truth (black), SLAM (blue), odometry (orange)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    import se2

    f = row["_figure"]
    plan, m = f["plan"], f["map"]
    walls = plan.cell_centers(plan.occupied())
    occ = se2.transform_points(f["start"], m.cell_centers(m.occupied()))
    # one RGB raster on the plan's grid: walls grey, SLAM occupied cells red (both: dark red)
    h, w = plan.data.shape
    pad = 60  # cells of margin for map cells outside the plan
    img = np.ones((h + 2 * pad, w + 2 * pad, 3))
    rc = plan.world_to_cell(walls) + pad
    img[rc[:, 0], rc[:, 1]] = (0.6, 0.6, 0.6)
    rc = plan.world_to_cell(occ) + pad
    inside = (rc[:, 0] >= 0) & (rc[:, 1] >= 0) & (rc[:, 0] < h + 2 * pad) & (rc[:, 1] < w + 2 * pad)
    rc = rc[inside]
    hit = img[rc[:, 0], rc[:, 1], 1] < 0.9
    img[rc[:, 0], rc[:, 1]] = np.where(hit[:, None], (0.5, 0.0, 0.0), (1.0, 0.0, 0.0))
    res, ox, oy = plan.resolution, plan.origin[0] - pad * plan.resolution, plan.origin[1] - pad * plan.resolution
    fig, ax = plt.subplots(figsize=(12, 12 * h / max(w, 1) + 1.5), dpi=130)
    ax.imshow(img, origin="lower", extent=(ox, ox + img.shape[1] * res, oy, oy + img.shape[0] * res), interpolation="nearest")
    ax.plot([], [], c="0.6", lw=4, label="plan walls")
    ax.plot([], [], c="red", lw=4, label="SLAM map where no wall is (dark red: on a wall)")
    ax.plot(f["odom"][:, 0], f["odom"][:, 1], c="orange", lw=0.6, label="odometry")
    ax.plot(f["truth"][:, 0], f["truth"][:, 1], c="black", lw=0.6, label="truth")
    ax.plot(f["poses"][:, 0], f["poses"][:, 1], c="tab:blue", lw=0.6, ls="--", label="SLAM")
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{row['name']}: relations {row['trans_mean']:.3f} m, revisits {row.get('revisit_trans_mean', float('nan')):.3f} m"
                 f" (max {row.get('revisit_trans_max', float('nan')):.2f}), ATE {row['ate_m']:.3f} m, precision {row['map_precision']:.3f},"
                 f" ghost walls {100 * row['ghost_wall_share']:.1f} %; odometry end {row['odometry_end_error_m']:.1f} m off", fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=12, help="logs 0..N-1 (kinds cycle ring, aces, killian, corridor)")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--kind", default=None, help="only this kind (ring, aces, killian, corridor)")
    p.add_argument("--drift", type=float, default=1.0, help="scale on every systematic odometry error")
    p.add_argument("--max-route-m", type=float, default=None, help="cut each route to its first N metres")
    p.add_argument("--workers", type=int, default=2, help="parallel processes")
    p.add_argument("--logs-dir", type=Path, default=None, help="keep the written logs here (default: a temp folder)")
    p.add_argument("--figure", type=Path, default=None, help="PNG of the worst log's map over its plan")
    p.add_argument("--jsonl", type=Path, default=None, help="append each row here as it arrives")
    args = p.parse_args()
    from tqdm import tqdm

    if args.kind is not None:
        from spider_sim.worlds.carmen_plans import KINDS

        if args.kind not in KINDS:
            print(f"bench_slam_carmen_stress: --kind must be one of {', '.join(KINDS)}, got '{args.kind}'", file=sys.stderr)
            return 2
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    folder = args.logs_dir or Path(tempfile.mkdtemp(prefix="carmen-stress-"))
    os.environ.update(THREAD_ENV)
    rows: list[dict] = []
    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = {pool.submit(one, s, args.drift, args.kind, str(folder), args.max_route_m, args.figure is not None): s for s in seeds}
        for fut in tqdm(as_completed(futures), total=len(futures), desc="carmen logs", unit="log", file=sys.stderr):
            row = fut.result()
            print(f"{row['name']}: relations {row['trans_mean']:.4f} m, revisits {row.get('revisit_trans_mean', float('nan')):.4f} m,"
                  f" ATE {row['ate_m']:.3f} m, precision {row['map_precision']:.3f} (aligned {row['map_precision_aligned']:.3f}), ghost {row['ghost_wall_share_aligned']:.3f}", file=sys.stderr)
            rows.append(row)
            if args.jsonl:
                with open(args.jsonl, "a") as f:
                    f.write(json.dumps({k: v for k, v in row.items() if k != "_figure"}) + "\n")
    rows.sort(key=lambda r: r["seed"])
    worst = max(rows, key=lambda r: (r.get("revisit_trans_mean") or 0.0, r["trans_mean"]))
    if args.figure is not None:
        write_figure(worst, args.figure)
    for r in rows:
        r.pop("_figure", None)
    ok = [r for r in rows if (r.get("revisit_trans_mean") or 0.0) <= REVISIT_GOAL_M and r["ghost_wall_share_aligned"] <= GHOST_GOAL]
    summary = {
        "logs": len(rows), "drift": args.drift,
        "held": len(ok), "held_share": len(ok) / max(len(rows), 1),
        "goal": f"revisit relations <= {REVISIT_GOAL_M} m and ghost walls <= {GHOST_GOAL:.0%} of the map (rigidly aligned)",
        "trans_mean_median": sorted(r["trans_mean"] for r in rows)[len(rows) // 2],
        "trans_mean_max": max(r["trans_mean"] for r in rows),
        "worst": worst["name"], "wall_s": round(time.perf_counter() - t0, 1),
        "load_avg_1min_start": load0, "load_avg_1min_end": os.getloadavg()[0], "logs_dir": str(folder),
        "figure": None if args.figure is None else str(args.figure),
    }
    print(json.dumps({"summary": summary, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
