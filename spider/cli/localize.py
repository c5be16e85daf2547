"""`spider localize LOG --map MAP.yaml --out DIR`: Monte Carlo localisation over a recorded log, offline.

LOG is a CARMEN log (.log/.clf, plain or .gz), an MCAP recording (`spider run --record run.mcap`, or a
ROS 2 bag with LaserScan and Odometry: slam/mcap_log.py) or a spider msgpack log (`spider run --record
run.msgpack`), detected from the content; MAP is any map_server YAML (ours from `spider run` / `spider slam`, or
one made elsewhere). The filter starts at --initial-pose, or spread over the map with --global;
by default at the log's start pose (the spawn of a spider log, the origin for CARMEN: where
`spider slam` starts its map). Everything is checked before anything runs. Outputs, as a mapping
run's: trajectory.tum (the estimate at every scan), ground_truth.tum (sim logs), metrics.json
(ATE and convergence time when the log has ground truth: a sim recording, MCAP or msgpack; Kuemmerle
relations with --relations; particle counts, update cost; ``map_mismatch`` when the scans never fit
the map, see spider/estimators/localization_runner.py) and config.json (the effective AmclConfig).
Exit code 0, or 4 (EXIT_MAP_MISMATCH) when the map does not match: a warning line said so during the
run, the outputs are written, and metrics.json says why (``map_mismatch_reason``). A stop signal
(Ctrl-C, SIGTERM, SIGHUP) ends the feed between two scans; the outputs cover the scans so far and
metrics.json's "interrupted" names the signal (exit code 128 + its number).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from spider.cli.inputs import INPUT_FILE, OUTPUT_DIR, text_input
from spider.cli.slam import RELATIONS
from spider.errors import ConfigError

MAP_YAML = text_input("a map YAML (image, resolution, origin), not the map's image")

HELP = "localise on a saved map over a CARMEN log, an MCAP recording or a spider msgpack log; write trajectory.tum, metrics.json"
EXAMPLES = """examples:
  spider run --world office --record runs/walk/log.msgpack --out runs/walk     # a log and its map
  spider localize runs/walk/log.msgpack --map runs/walk/map.yaml --out runs/walk-loc
  spider localize runs/walk/log.msgpack --map models/worlds/office.yaml --global --out runs/walk-global
  spider slam data/datasets/intel.log.gz --out runs/intel
  spider localize data/datasets/intel.log.gz --map runs/intel/map.yaml --out runs/intel-loc \\
      --relations data/datasets/intel.relations
"""

CARMEN_MAX_RANGE_M = 25.0  # as SlamConfig.for_carmen
EXIT_MAP_MISMATCH = 4  # `spider localize` and `spider run --map`: outputs written, but the map does not match the place


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", type=INPUT_FILE, help="CARMEN .log/.clf (optionally .gz), MCAP recording (.mcap) or spider msgpack log")
    p.add_argument("--map", type=MAP_YAML, required=True, help="map YAML (map_server / Nav2 format)")
    p.add_argument("--out", type=OUTPUT_DIR, required=True, help="output directory (created; files in it are replaced)")
    start = p.add_mutually_exclusive_group()
    start.add_argument("--initial-pose", default=None, metavar="X,Y,YAW", help="start pose [m, m, rad] in the map frame")
    start.add_argument("--global", dest="global_", action="store_true", help="global localisation: start spread over the free space")
    p.add_argument("--relations", type=RELATIONS, default=None, metavar="FILE", help="Kuemmerle .relations file: relations error in metrics.json")
    p.add_argument("--max-scans", type=int, default=None, metavar="N", help="use only the first N scans")
    p.add_argument("--nav2", action="store_true", help="Nav2 AMCL's default parameters instead of ours")
    p.add_argument("--refine", choices=("auto", "off", "field", "icp"), default="auto",
                   help="scan-to-map refinement of the estimate (auto: ICP fused over scans on CARMEN logs, off on spider logs)")
    p.add_argument("--seed", type=int, default=0, help="seed of the filter's random numbers (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_map_arguments(parser: argparse.ArgumentParser) -> None:
    """`spider run`'s localisation flags (for the lead to add to run.py): --map, --initial-pose, --global."""
    parser.add_argument("--map", type=MAP_YAML, default=None, help="localise on this saved map (YAML) instead of mapping")
    start = parser.add_mutually_exclusive_group()
    start.add_argument("--initial-pose", default=None, metavar="X,Y,YAW", help="with --map: start pose [m, m, rad] (default: the spawn in the sim, the origin on the robot)")
    start.add_argument("--global", dest="global_", action="store_true", help="with --map: global localisation from a uniform spread")


def parse_pose(text: str) -> Any:
    """'X,Y,YAW' -> (3,) array; ConfigError naming the flag otherwise."""
    import numpy as np

    try:
        pose = np.array([float(v) for v in text.split(",")])
    except ValueError:
        pose = np.zeros(0)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ConfigError(f"--initial-pose must be X,Y,YAW (metres, metres, radians), got '{text}'")
    return pose


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from localization import AmclConfig, load_map
    from slam.map_io import MapFormatError
    from spider.cli.slam import load_scans
    from spider.session.memory import fix_mmap_threshold

    fix_mmap_threshold()  # large freed buffers back to the OS (spider/session/memory.py)
    # everything that can be wrong is checked first
    kind, scans, start = load_scans(args.log, args.max_scans)
    try:
        grid = load_map(args.map)
    except MapFormatError as exc:
        raise ConfigError(str(exc)) from exc
    if kind in ("spider", "mcap") and any(s.odom_pose is None for s in scans):
        raise ConfigError(f"{args.log}: the log has scans without odometry (localisation needs the gait odometry)")
    from spider.cli.slam import read_relations_arg

    relations = read_relations_arg(args.relations)
    initial = None if args.global_ else (parse_pose(args.initial_pose) if args.initial_pose else start)
    if args.nav2:
        config = AmclConfig.nav2_defaults()
        if kind == "carmen":
            config = config.with_(laser_min_range=0.1, laser_max_range=CARMEN_MAX_RANGE_M)
    else:
        config = AmclConfig.for_carmen() if kind == "carmen" else AmclConfig()
    if args.refine != "auto":
        config = config.with_(refine=args.refine != "off", **({"refine_method": args.refine} if args.refine != "off" else {}))
    truth = None
    if kind in ("spider", "mcap") and scans and all(s.truth_pose is not None for s in scans):
        truth = np.array([s.truth_pose for s in scans])
    from tqdm import tqdm

    from spider.estimators.localization_runner import localize_scans, stderr_warning
    from spider.robot.lifecycle import deferred, stop_signal

    bar = (lambda it: tqdm(it, desc="localize", unit="scan", file=sys.stderr, mininterval=0.5)) if not args.quiet else None
    with deferred():  # a stop signal ends the feed between two scans (spider/robot/lifecycle.py) ...
        try:
            runner, metrics = localize_scans(scans, grid, config, initial, args.seed, progress=bar,
                                             warn=stderr_warning("spider localize", args.map),
                                             stop=lambda: stop_signal() is not None)
        except ValueError as exc:
            raise ConfigError(str(exc)) from exc
        metrics["interrupted"] = stop_signal()
        # ... and from now on does not cost the outputs
        return _write_outputs(args, runner, metrics, kind, config, initial, relations, truth)


def _write_outputs(args: argparse.Namespace, runner: Any, metrics: dict, kind: str, config: Any, initial: Any,
                   relations: Any, truth: Any) -> int:
    """Relations scores, trajectory.tum (ground_truth.tum), metrics.json, config.json; the summary line -> exit code."""
    from slam import evaluation
    from slam.tum import write_tum
    from spider.session.metrics import localization_metrics
    from spider.session.outputs import write_json

    stamps, poses = runner.trajectory()
    if truth is not None:
        truth = truth[:len(stamps)]
    metrics.update(localization_metrics(runner, stamps, poses, truth))
    metrics.update({"log": str(args.log), "kind": kind, "map": str(args.map), "start": "global" if initial is None else list(map(float, initial))})
    if relations is not None:
        scored = evaluation.relations_error(stamps, poses, *relations)
        metrics.update({f"relations_{k}" if k in ("count", "missing", "interpolated") else k: v for k, v in scored.items()})
    args.out.mkdir(parents=True, exist_ok=True)
    write_tum(args.out / "trajectory.tum", stamps, poses)
    if truth is not None:
        write_tum(args.out / "ground_truth.tum", stamps, truth)
    write_json(args.out / "metrics.json", metrics)
    write_json(args.out / "config.json", {"amcl": config.to_dict(), "command_line": sys.argv, "seed": args.seed})
    summary = f"{metrics['scans']} scans, {metrics['filter_updates']} filter updates in {metrics['wall_s']:.1f} s"
    if "ate_rmse_m" in metrics:
        summary += f"; ATE {metrics['ate_rmse_m']:.4f} m, converged after {metrics['converged_s']} s"
    if relations is not None:
        summary += f"; relations {metrics['trans_mean']:.4f} m / {metrics['rot_mean_deg']:.3f} deg"
    if metrics["map_mismatch"]:
        summary += "; THE MAP DOES NOT MATCH (metrics.json: map_mismatch)"
    if metrics["interrupted"]:
        summary = f"stopped early by {metrics['interrupted']}: " + summary
    print(f"spider localize: {summary} -> {args.out}", file=sys.stderr)
    return EXIT_MAP_MISMATCH if metrics["map_mismatch"] else 0
