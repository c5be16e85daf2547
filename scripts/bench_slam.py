"""Benchmark the SLAM engine on the CARMEN datasets (Kuemmerle 2009 relations): one JSON object on stdout.

Each dataset (a .log/.clf[.gz] with a NAME.relations beside it) runs in its own child process, so
peak_rss_mb (resource.getrusage ru_maxrss) is that dataset's own peak. Progress goes to stderr.
realtime_factor is log duration / wall seconds of the SLAM run (every scan, then finish); on a shared
machine it follows the load, so cpu_realtime_factor divides by the process's CPU seconds instead
(user + system, time.process_time). BLAS/OpenMP/numba thread pools are pinned to 1 (THREAD_ENV); global
SLAM runs on one worker thread beside the front end (slam/global_worker.py: the same trajectory as in
step), so cpu_s counts both threads and main_thread_cpu_s the front end's; --in-step runs everything in
the one main thread (main_thread_cpu_s = cpu_s).
  .venv/bin/python scripts/bench_slam.py                       # all datasets in data/datasets
  .venv/bin/python scripts/bench_slam.py --only mit-csail --no-odometry
  .venv/bin/python scripts/bench_slam.py --only intel --in-step   # global SLAM in the main thread
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PUBLISHED = {  # relations translational error [m], mean (datasets README): Cartographer, graph mapping, GMapping
    "intel": {"cartographer": 0.0229, "graph_mapping": 0.031, "gmapping": 0.070},
    "mit-csail": {"cartographer": 0.0319, "graph_mapping": 0.004, "gmapping": 0.049},
    "fr-clinic": {"open_karto_measured_here": 3.14},  # data/datasets/README.md; no published Cartographer number
}


THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}


def find_datasets(folder: Path) -> dict[str, tuple[Path, Path]]:
    """name -> (log, relations) for every log with a NAME.relations beside it."""
    found = {}
    for log in sorted(folder.iterdir()):
        name = log.name.split(".")[0]
        if log.suffix in (".log", ".clf", ".gz") and (folder / f"{name}.relations").is_file():
            found[name] = (log, folder / f"{name}.relations")
    return found


def machine() -> dict:
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")), platform.processor()) if os.path.exists("/proc/cpuinfo") else platform.processor()
    import numpy
    import scipy

    return {"cpu": cpu, "cores": os.cpu_count(), "load_avg_1min": os.getloadavg()[0], "python": platform.python_version(),
            "numpy": numpy.__version__, "scipy": scipy.__version__, "platform": platform.platform(),
            "reference_cpu_s": reference_cpu_s()}


def reference_cpu_s(repeats: int = 5) -> float:
    """CPU seconds of a fixed single-thread workload (a Python loop and a numpy sort), the fastest of ``repeats``.

    Shared virtual machines change speed by up to 2x from one hour to the next (seen here: the same Intel
    run took 21 s or 37 s of front-end CPU); this number says at which speed the real-time factors were
    measured (0.034-0.037 s on the 2-core EPYC of the README when it is fast). The machine block has one,
    each log's run one before and one after.
    """
    import numpy

    data = numpy.random.default_rng(0).random(400_000)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        total = 0
        for i in range(300_000):
            total += i * i
        numpy.sort(data)
        best = min(best, time.process_time() - t0)
    return best


def fixed_mmap_threshold() -> bool:
    """What `spider slam` does first (spider/session/memory.py says why), so peak_rss_mb is the product's."""
    sys.path.insert(0, str(REPO))
    from spider.session.memory import fix_mmap_threshold

    return fix_mmap_threshold()


def run_one(log: Path, relations: Path, use_odometry: bool, max_scans: int | None, global_thread: bool = True) -> dict:
    """Run the engine over one log in this process -> metrics dict."""
    mmap_fixed = fixed_mmap_threshold()
    sys.path.insert(0, str(REPO))
    import numpy as np

    from slam.evaluation import evaluate_relations_file
    from tqdm import tqdm
    from slam.logs import load_scans, replay

    reference_before = reference_cpu_s()
    t0 = time.perf_counter()
    kind, scans, start = load_scans(log, max_scans)
    load_s = time.perf_counter() - t0
    cpu0, thread0 = time.process_time(), time.thread_time()
    engine, metrics = replay(kind, scans, start, use_odometry=use_odometry, progress=lambda it: tqdm(it, desc="slam", unit="scan", file=sys.stderr, mininterval=0.5),
                             global_thread=global_thread)
    cpu_s, thread_s = time.process_time() - cpu0, time.thread_time() - thread0
    stamps, poses = engine.trajectory()
    r = evaluate_relations_file(stamps, poses, relations)
    odom = evaluate_relations_file(np.array([s.stamp for s in scans]), np.array([s.odom_pose for s in scans]), relations)
    local = engine.local
    return {
        "trans_mean": r["trans_mean"], "trans_std": r["trans_std"], "rot_mean_deg": r["rot_mean_deg"], "rot_std_deg": r["rot_std_deg"],
        "relations_scored": r["count"], "relations_missing": r["missing"],
        "realtime_factor": metrics["realtime_factor"], "scans_per_s": metrics["scans_per_s"], "wall_s": metrics["wall_s"],
        "cpu_realtime_factor": metrics["data_s"] / max(cpu_s, 1e-9), "cpu_s": cpu_s, "main_thread_cpu_s": thread_s,
        "load_avg_1min_end": os.getloadavg()[0],
        "data_s": metrics["data_s"], "load_s": load_s, "scans": metrics["scans"], "loop_closures": metrics["loop_closures"],
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "odometry": use_odometry,
        "odometry_alone_trans_mean": odom["trans_mean"], "odometry_alone_rot_mean_deg": odom["rot_mean_deg"],
        "odometry_fallbacks": int(local.odometry_fallbacks), "degenerate_directions": int(local.degenerate),
        "refinements_rejected": int(local.refine_rejected), "empty_scans": int(engine.empty_scans),
        "rejected_closures": int(engine.glob.rejected_closures), "edges_removed": int(engine.glob.removed),
        "edges_restored": int(engine.glob.restored), "overlap_accepted": int(engine.glob.search.overlap_accepted),
        "mmap_threshold_fixed": mmap_fixed, "global_thread": global_thread,
        "reference_cpu_s": [reference_before, reference_cpu_s()],
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--datasets", type=Path, default=REPO / "data" / "datasets", help="folder of logs + .relations")
    p.add_argument("--only", nargs="+", default=None, metavar="NAME", help="dataset names (default: all found)")
    p.add_argument("--no-odometry", action="store_true", help="scan matching only")
    p.add_argument("--max-scans", type=int, default=None, help="first N scans of each log")
    p.add_argument("--in-step", action="store_true", help="global SLAM in the main thread (no worker thread)")
    p.add_argument("--child", nargs=2, metavar=("LOG", "RELATIONS"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print(json.dumps(run_one(Path(args.child[0]), Path(args.child[1]), not args.no_odometry, args.max_scans,
                                 not args.in_step)))
        return 0
    datasets = find_datasets(args.datasets)
    if args.only:
        missing = sorted(set(args.only) - set(datasets))
        if missing:
            p.error(f"unknown dataset(s) {', '.join(missing)}; found: {', '.join(datasets)}")
        datasets = {k: v for k, v in datasets.items() if k in args.only}
    result = {"machine": machine(), "datasets": {}, "published_trans_mean_m": PUBLISHED}
    for name, (log, relations) in datasets.items():
        print(f"bench_slam: {name} ({log.name})", file=sys.stderr)
        cmd = [sys.executable, __file__, "--child", str(log), str(relations)]
        cmd += ["--no-odometry"] if args.no_odometry else []
        cmd += ["--in-step"] if args.in_step else []
        cmd += ["--max-scans", str(args.max_scans)] if args.max_scans else []
        child = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, check=False, env={**os.environ, **THREAD_ENV})
        if child.returncode != 0:
            result["datasets"][name] = {"error": f"exit code {child.returncode}"}
            continue
        result["datasets"][name] = json.loads(child.stdout.strip().splitlines()[-1])
        print(f"bench_slam: {name}: {json.dumps(result['datasets'][name])}", file=sys.stderr)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
