"""Where the SLAM engine's time goes on one log: CPU seconds per stage, one JSON object on stdout.

Wraps the engine's stage functions with process-CPU timers (time.process_time: on a shared machine
the wall clock follows the load, CPU time much less), runs the whole log in this process as
scripts/bench_slam.py does (same mmap threshold, one thread), then builds the final map. Stages nest:
``global.loop_search`` holds ``global.loop_bnb`` (branch-and-bound), ``global.loop_levels``
(precomputed max-grids, with their cache misses) and ``global.loop_refine``; ``local.total`` holds the
front end's parts. The timers cost about 1 us a call (~0.1 s on Intel). Progress goes to stderr.
  .venv/bin/python scripts/profile_slam.py data/datasets/intel.log.gz
  .venv/bin/python scripts/profile_slam.py data/datasets/fr-clinic.log.gz --max-scans 2000 --no-map
"""

from __future__ import annotations

import argparse
import collections
import functools
import json
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))

CPU: collections.Counter = collections.Counter()
CALLS: collections.Counter = collections.Counter()


def timed(owner, name: str, label: str) -> None:  # noqa: ANN001
    """Replace owner.name by a wrapper adding its process CPU time to CPU[label]."""
    f = getattr(owner, name, None)
    if f is None:  # an older tree without this stage
        return

    @functools.wraps(f)
    def wrapper(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        t0 = time.process_time()
        try:
            return f(*args, **kwargs)
        finally:
            CPU[label] += time.process_time() - t0
            CALLS[label] += 1

    setattr(owner, name, wrapper)


def instrument() -> dict:
    """Wrap the stages; returns counters the wrappers fill that are not times (cache misses)."""
    import slam.engine as engine
    import slam.global_slam as global_slam
    import slam.local_slam as local_slam
    import slam.loop_closure as loop_closure
    import slam.submap as submap

    timed(engine, "scan_to_points", "preprocess.points")
    timed(engine, "voxel_filter", "preprocess.voxel")
    timed(local_slam.LocalSlam, "add", "local.total")
    timed(local_slam.LocalSlam, "_fast_match", "local.fast_path_refine")
    timed(local_slam.LocalSlam, "_match", "local.search_and_refine")
    timed(local_slam, "match", "local.search_bnb")
    timed(local_slam.LocalSlam, "_levels", "local.search_levels")
    timed(local_slam.LocalSlam, "_odometry_along_degenerate", "local.degeneracy")
    timed(submap.Submap, "insert", "local.submap_insert")
    timed(submap.Submap, "finish", "local.submap_finish")
    timed(global_slam.GlobalSlam, "add", "global.total")
    timed(global_slam.GlobalSlam, "_search_constraints", "global.loop_search")
    timed(loop_closure, "match", "global.loop_bnb")
    timed(loop_closure, "refine_pose", "global.loop_refine")
    timed(global_slam.GlobalSlam, "_match_information", "global.loop_information")
    timed(global_slam.GlobalSlam, "optimize", "global.optimize")
    timed(global_slam.GlobalSlam, "_search_wide", "global.wide_total")
    timed(global_slam.GlobalSlam, "_try_wide_many", "global.wide_try")
    timed(global_slam.GlobalSlam, "_vote", "global.wide_vote")
    timed(global_slam.GlobalSlam, "_place_step", "global.place_total")
    timed(global_slam.GlobalSlam, "_local_cloud", "global.place_cloud")
    import slam.place_recognition as place_recognition

    timed(place_recognition.PlaceIndex, "describe", "global.place_describe")
    timed(place_recognition.PlaceIndex, "query", "global.place_query")
    import slam.pose_graph as pose_graph

    timed(pose_graph.PoseGraph, "optimize", "graph.optimize")
    timed(pose_graph.PoseGraph, "_cost", "graph.cost")
    timed(pose_graph.PoseGraph, "edge_chi2", "graph.edge_chi2")
    timed(pose_graph._NormalEquations, "__init__", "graph.structure")
    timed(pose_graph._NormalEquations, "assemble", "graph.assemble")
    timed(pose_graph._NormalEquations, "solve", "graph.solve")
    counts = {"levels_requests": 0, "levels_misses": 0}
    levels = loop_closure.LoopClosureSearch.levels

    @functools.wraps(levels)
    def counted_levels(self, sm):  # noqa: ANN001, ANN202
        counts["levels_requests"] += 1
        counts["levels_misses"] += sm.index not in self._cache
        return levels(self, sm)

    loop_closure.LoopClosureSearch.levels = counted_levels
    init = loop_closure.LoopClosureSearch.__init__

    @functools.wraps(init)
    def one_thread(self, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        init(self, *args, **kwargs)
        self.threads = 1  # branch-and-bound in this thread too: process CPU per stage means one thread

    loop_closure.LoopClosureSearch.__init__ = one_thread
    timed(loop_closure.LoopClosureSearch, "levels", "global.loop_levels")
    timed(engine.SlamEngine, "finish", "finish.optimize")
    return counts


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", type=Path, help="CARMEN log (.log/.clf[.gz]) or a spider recording")
    p.add_argument("--max-scans", type=int, default=None, metavar="N", help="first N scans only")
    p.add_argument("--no-map", action="store_true", help="skip the final occupancy map")
    args = p.parse_args()
    from bench_slam import fixed_mmap_threshold

    mmap_fixed = fixed_mmap_threshold()
    counts = instrument()
    from tqdm import tqdm
    from slam.logs import load_scans, replay

    t0 = time.process_time()
    kind, scans, start = load_scans(args.log, args.max_scans)
    CPU["load_log"] = time.process_time() - t0
    t0, w0 = time.process_time(), time.perf_counter()
    engine, metrics = replay(kind, scans, start, progress=lambda it: tqdm(it, desc="slam", unit="scan", file=sys.stderr, mininterval=0.5),
                             global_thread=False)  # one thread: CPU per stage
    CPU["slam.total"], wall = time.process_time() - t0, time.perf_counter() - w0
    if not args.no_map:
        t0 = time.process_time()
        engine.occupancy_map()
        CPU["final_map"] = time.process_time() - t0
    n = metrics["scans"]
    stages = {k: {"cpu_s": round(v, 3), "ms_per_scan": round(1e3 * v / max(n, 1), 4), "calls": CALLS.get(k, 1),
                  "share_of_slam": round(v / max(CPU["slam.total"], 1e-9), 4)} for k, v in sorted(CPU.items())}
    print(json.dumps({
        "log": str(args.log), "scans": n, "data_s": metrics["data_s"], "slam_cpu_s": CPU["slam.total"], "slam_wall_s": wall,
        "cpu_realtime_factor": metrics["data_s"] / max(CPU["slam.total"], 1e-9), "realtime_factor": metrics["data_s"] / max(wall, 1e-9),
        "load_avg_1min_end": os.getloadavg()[0], "mmap_threshold_fixed": mmap_fixed, "loop_closures": metrics["loop_closures"],
        **counts, "stages": stages,
    }, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
