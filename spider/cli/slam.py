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

from spider.cli.inputs import INPUT_FILE, OUTPUT_DIR, text_input
from spider.errors import ConfigError

RELATIONS = text_input("a Kuemmerle .relations file (text lines of relative poses)")

HELP = "run SLAM over a CARMEN log, an MCAP recording or a spider msgpack log; write trajectory.tum, map.yaml/pgm/png, metrics.json"
EXAMPLES = """examples:
  spider slam data/datasets/mit-csail.clf.gz --out runs/mit --relations data/datasets/mit-csail.relations
  spider slam data/datasets/intel.log.gz --out runs/intel --no-odometry     # scan matching only
  spider slam runs/walk/run.mcap --out runs/walk-slam                        # a `spider run --record` recording
  spider slam runs/walk/log.msgpack --out runs/walk-slam                     # an older msgpack log
  spider slam data/datasets/intel.log.gz --out runs/intel-500 --max-scans 500
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", type=INPUT_FILE, help="CARMEN .log/.clf (optionally .gz), MCAP recording (.mcap) or spider msgpack log")
    p.add_argument("--out", type=OUTPUT_DIR, required=True, help="output directory (created; files in it are replaced)")
    p.add_argument("--no-odometry", action="store_true", help="ignore the log's odometry (scan matching only)")
    p.add_argument("--max-scans", type=int, default=None, metavar="N", help="use only the first N scans")
    p.add_argument("--relations", type=RELATIONS, default=None, metavar="FILE",
                   help="Kuemmerle .relations file: adds trans_mean/std, rot_mean_deg/std to metrics.json")
    p.add_argument("--resolution", type=float, default=0.05, help="map resolution [m/cell] (default 0.05)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def load_scans(path: Path, max_scans: int | None = None) -> tuple[str, list[Any], Any]:
    """slam.logs.load_scans, with the cut-short warning on stderr."""
    from slam.logs import load_scans as load

    return load(path, max_scans, on_truncated=lambda msg: print(f"spider slam: warning: {msg}", file=sys.stderr))


def run_engine(kind: str, scans: list[Any], start: Any, use_odometry: bool = True, progress: bool = True) -> tuple[Any, dict]:
    """slam.logs.replay with a progress bar on stderr; a stop signal ends the feed between two scans
    (spider/robot/lifecycle.py) and the scans so far are finished as at the end."""
    from tqdm import tqdm

    from slam.logs import replay
    from spider.robot.lifecycle import deferred, stop_signal

    bar = (lambda it: tqdm(it, desc="slam", unit="scan", file=sys.stderr, mininterval=0.5)) if progress else None
    with deferred():
        engine, timing = replay(kind, scans, start, use_odometry, progress=bar, stop=lambda: stop_signal() is not None)
    timing["interrupted"] = stop_signal()  # the stop signal that ended the feed early ('SIGTERM', ...), or None
    return engine, timing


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
