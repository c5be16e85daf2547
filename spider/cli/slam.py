"""`spider slam LOG --out DIR`: run the SLAM engine over a recorded log as fast as it can.

LOG is a CARMEN log (.log/.clf, plain or .gz: FLASER/ROBOTLASER1/ODOM), an MCAP recording
(`spider run --record run.mcap`, replayed exactly from its /spider/scan_event channel; or any ROS 2
bag with a sensor_msgs/LaserScan and nav_msgs/Odometry, see slam/mcap_log.py) or an older spider
msgpack log (`spider run --record run.msgpack`); the kind is detected from the content. The whole log (and the
relations file) is parsed before anything runs, and the outputs are written to a temporary folder
and moved into DIR at the end, so bad input leaves DIR untouched. A stop signal (Ctrl-C, SIGTERM,
SIGHUP) ends the feed between two scans: the map of the scans so far is finished and written, and
metrics.json's "interrupted" names the signal (exit code 128 + its number). Outputs: trajectory.tum (a pose
for every scan, stamp = the scan's stamp), map.yaml/map.pgm/map.png (Nav2 conventions),
metrics.json and config.json (the effective SlamConfig), written by spider.session.outputs.write_json
(strict JSON: a number that is not there, e.g. relations that match nothing, is null, never NaN).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from spider.errors import ConfigError

HELP = "run SLAM over a CARMEN log, an MCAP recording or a spider msgpack log; write trajectory.tum, map.yaml/pgm/png, metrics.json"
EXAMPLES = """examples:
  spider slam data/datasets/mit-csail.clf.gz --out runs/mit --relations data/datasets/mit-csail.relations
  spider slam data/datasets/intel.log.gz --out runs/intel --no-odometry     # scan matching only
  spider slam runs/walk/run.mcap --out runs/walk-slam                        # a `spider run --record` recording
  spider slam runs/walk/log.msgpack --out runs/walk-slam                     # an older msgpack log
  spider slam data/datasets/intel.log.gz --out runs/intel-500 --max-scans 500
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", type=Path, help="CARMEN .log/.clf (optionally .gz), MCAP recording (.mcap) or spider msgpack log")
    p.add_argument("--out", type=Path, required=True, help="output directory (created; files in it are replaced)")
    p.add_argument("--no-odometry", action="store_true", help="ignore the log's odometry (scan matching only)")
    p.add_argument("--max-scans", type=int, default=None, metavar="N", help="use only the first N scans")
    p.add_argument("--relations", type=Path, default=None, metavar="FILE",
                   help="Kuemmerle .relations file: adds trans_mean/std, rot_mean_deg/std to metrics.json")
    p.add_argument("--resolution", type=float, default=0.05, help="map resolution [m/cell] (default 0.05)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def load_scans(path: Path, max_scans: int | None = None) -> tuple[str, list[Any], Any]:
    """Parse a whole log -> (kind 'carmen' | 'mcap' | 'spider', scans in file order, initial pose (3,))."""
    import numpy as np

    from slam import carmen, mcap_log, spider_log

    try:
        if not path.is_file():
            raise ConfigError(f"log not found: {path}")
        if mcap_log.is_mcap(path):
            header, scans = mcap_log.load_log(path)
            kind, start = "mcap", np.asarray(header.get("spawn") or np.zeros(3), dtype=float).reshape(3)
            if header.get("truncated"):
                print(f"spider slam: warning: {path} was cut short (the recorder was not closed); "
                      f"replaying the {len(scans)} scans before the cut", file=sys.stderr)
        elif spider_log.is_spider_log(path):
            header, scans = spider_log.load_log(path)
            kind, start = "spider", np.asarray(header.get("spawn") or np.zeros(3), dtype=float).reshape(3)
        else:
            scans, _odom = carmen.load_log(path)
            kind, start = "carmen", np.zeros(3)
    except (carmen.CarmenFormatError, spider_log.SpiderLogError, mcap_log.McapLogError) as exc:
        raise ConfigError(str(exc)) from exc
    if max_scans is not None:
        if max_scans < 1:
            raise ConfigError(f"--max-scans must be >= 1, got {max_scans}")
        scans = scans[:max_scans]
    return kind, scans, start


def run_engine(kind: str, scans: list[Any], start: Any, use_odometry: bool = True, progress: bool = True,
               global_thread: bool = True) -> tuple[Any, dict]:
    """Feed every scan to a SlamEngine, finish it -> (engine, timing dict: scans, wall_s, data_s, ...).

    global_thread: global SLAM on a worker thread beside the front end (slam/global_worker.py; the same
    trajectory, on two cores); False runs it in step (one thread, for per-stage CPU profiles).
    """
    import numpy as np
    from tqdm import tqdm

    from slam import SlamConfig, SlamEngine
    from spider.robot.lifecycle import deferred, stop_signal

    if kind == "carmen":
        config = SlamConfig.for_carmen() if use_odometry else SlamConfig.for_carmen_no_odometry()
    else:
        config = SlamConfig.for_lidar_360()
    if not use_odometry:
        config = config.with_changes(use_odometry=False)
    engine = SlamEngine(config, initial_pose=start, global_thread=global_thread)
    t0 = time.perf_counter()
    fed = 0
    with deferred():  # a stop signal ends the feed between two scans, and the map of those is finished as at the end
        for scan in tqdm(scans, desc="slam", unit="scan", file=sys.stderr, disable=not progress, mininterval=0.5):
            if stop_signal() is not None:
                break
            odom = scan.odom_pose if use_odometry else None
            engine.add_scan(scan, odom_pose=odom, odom_cov=getattr(scan, "odom_cov", None))  # CARMEN scans have no covariance
            fed += 1
        engine.finish()
    wall = time.perf_counter() - t0
    scans = scans[:fed]
    stamps = np.array([s.stamp for s in scans])
    data_s = float(stamps.max() - stamps.min()) if len(stamps) > 1 else 0.0
    return engine, {
        "scans": len(scans), "wall_s": wall, "scans_per_s": len(scans) / max(wall, 1e-9), "data_s": data_s,
        "realtime_factor": data_s / max(wall, 1e-9), "loop_closures": int(engine.loop_closures),
        "interrupted": stop_signal(),  # the stop signal that ended the feed early ('SIGTERM', ...), or None
    }


def run(args: argparse.Namespace) -> int:
    from spider.session.memory import fix_mmap_threshold

    fix_mmap_threshold()  # before the log is parsed: peak memory within 1 GB on the hospital log (memory.py says why)
    kind, scans, start = load_scans(args.log, args.max_scans)
    relations = read_relations_arg(args.relations)
    if not args.resolution > 0:
        raise ConfigError(f"--resolution must be > 0, got {args.resolution}")
    from spider.robot.lifecycle import deferred

    engine, metrics = run_engine(kind, scans, start, use_odometry=not args.no_odometry, progress=not args.quiet)
    with deferred():  # a stop signal from now on does not cost the outputs
        _write_outputs(args, engine, metrics, kind, relations)
    return 0


def _write_outputs(args: argparse.Namespace, engine: Any, metrics: dict, kind: str, relations: Any) -> None:
    """Relations scores, then every output into a temporary folder moved into --out; the summary line."""
    from slam import evaluation, tum
    from slam.map_io import write_map
    from spider.session.outputs import write_json

    stamps, poses = engine.trajectory()
    metrics.update({"log": str(args.log), "kind": kind, "odometry": not args.no_odometry})
    if relations is not None:
        scored = evaluation.relations_error(stamps, poses, *relations)
        metrics.update({f"relations_{k}" if k in ("count", "missing", "interpolated") else k: v for k, v in scored.items()})
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".slam-", dir=args.out.parent))
    try:
        tum.write_tum(tmp / "trajectory.tum", stamps, poses)
        write_map(tmp / "map.yaml", engine.occupancy_map(args.resolution))
        write_json(tmp / "metrics.json", metrics)
        write_json(tmp / "config.json", engine.config.to_dict())
        args.out.mkdir(parents=True, exist_ok=True)
        for f in tmp.iterdir():
            os.replace(f, args.out / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    summary = f"{metrics['scans']} scans in {metrics['wall_s']:.1f} s ({metrics['realtime_factor']:.1f}x real time), {metrics['loop_closures']} loop closures"
    if relations is not None and metrics["relations_count"] == 0:
        summary += f"; relations: none of {metrics['relations_missing']} matched a scan stamp (statistics null)"
    elif relations is not None:
        summary += f"; relations {metrics['trans_mean']:.4f} m / {metrics['rot_mean_deg']:.3f} deg"
    if metrics["interrupted"]:
        summary = f"stopped early by {metrics['interrupted']}: " + summary
    print(f"spider slam: {summary} -> {args.out}", file=sys.stderr)


def read_relations_arg(path: Any) -> Any:
    """The --relations file (None when not given); a malformed one is a ConfigError naming the file and line."""
    from slam import evaluation

    if path is None:
        return None
    try:
        return evaluation.read_relations(path)
    except evaluation.RelationsFormatError as exc:
        raise ConfigError(str(exc)) from exc
