"""`spider run`: the closed loop (commands -> gait -> robot -> lidar -> SLAM) on any backend, with outputs."""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

HELP = "run the robot: commands -> gait -> robot -> lidar -> SLAM; writes map, trajectories and metrics"
EXAMPLES = """examples:
  spider run                                   # built-in default: sim, room world, route room_loop, 60 s
  spider run --duration 30 --out runs/short    # shorter, into a folder of your choice
  spider run --world office --route office_loop --rrd run.rrd
  spider run --commands my_route.txt --viz --realtime
  spider run --backend real --commands walk.txt   # the robot: paced by the wall clock
  spider run --record run.msgpack && spider slam run.msgpack --out replay

command file lines: 't vx vy wz' or 't WORD [SPEED]' (forward backward rotate_left rotate_right
stop power_on power_off), '#' comments; each command is held until the next line.
"""

DEFAULT_WORLD = "room"
DEFAULT_ROUTES = {"room": "room_loop", "office": "office_loop", "loop": "loop_corridor"}  # built-in world -> its built-in route


def default_route(world: str) -> str:
    """The built-in route written for a built-in world; ConfigError when there is none."""
    from spider.command_source import builtin_routes
    from spider.errors import ConfigError

    if world in DEFAULT_ROUTES:
        return DEFAULT_ROUTES[world]
    raise ConfigError(f"no built-in route for world '{world}': give --commands FILE or --route NAME "
                      f"(built-in routes: {', '.join(builtin_routes())})")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_run_arguments(parser)
    src = parser.add_mutually_exclusive_group()
    src.add_argument("--commands", type=Path, default=None, help="command file to drive the robot")
    src.add_argument("--route", default=None, help="built-in route (default: the world's own, room_loop in room, office_loop in office)")
    parser.add_argument("--duration", type=float, default=None, help="robot seconds to run (default: until the last command line)")
    parser.add_argument("--realtime", action="store_true", help="hold the sim to the wall clock (SLAM then runs beside the loop)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags `spider run` and `spider teleop` share: backend, world, seed, outputs, viewer, log, link key."""
    parser.add_argument("--backend", default="sim", help="sim, real or udp://HOST:PORT (default: sim)")
    parser.add_argument("--world", default=None, help=f"sim world: built-in name or a map YAML (default: {DEFAULT_WORLD})")
    parser.add_argument("--seed", type=int, default=0, help="seed of everything random in the sim (default 0)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: ./runs/<timestamp>/)")
    viz = parser.add_mutually_exclusive_group()
    viz.add_argument("--rrd", type=Path, default=None, help="record a Rerun file (headless)")
    viz.add_argument("--viz", action="store_true", help="open the Rerun viewer live")
    parser.add_argument("--record", type=Path, default=None, help="msgpack log of scans, commands and (sim) ground truth, for `spider slam`")
    parser.add_argument("--key", default=None, help="link key file for udp:// (default ~/.config/spider/link.key)")


@dataclass
class RunOptions:
    """Everything `spider run` and `spider teleop` take (CLI flags as plain values)."""

    backend: str = "sim"
    world: str | None = None
    commands: Path | None = None
    route: str | None = None
    duration_s: float | None = None
    seed: int = 0
    out: Path | None = None
    rrd: Path | None = None
    viz: bool = False
    realtime: bool = False
    record: Path | None = None
    progress: bool = True
    key: str | None = None  # link key file (udp backend)


def options_from_args(args: argparse.Namespace) -> RunOptions:
    return RunOptions(
        backend=args.backend, world=args.world, commands=args.commands, route=args.route, duration_s=args.duration,
        seed=args.seed, out=args.out, rrd=args.rrd, viz=args.viz, realtime=args.realtime, record=args.record,
        progress=not args.quiet, key=args.key,
    )


def default_out_dir(base: Path | None = None) -> Path:
    """./runs/<UTC timestamp>/ under the current folder (unique)."""
    root = (base or Path.cwd()) / "runs"
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d-%H%M%S")
    out, n = root / stamp, 1
    while out.exists():
        n += 1
        out = root / f"{stamp}-{n}"
    return out


def open_backend(opts: RunOptions, world: Any) -> tuple[Any, Any]:
    """The robot and the SLAM start pose: the world's spawn in the sim, the origin on the robot."""
    import numpy as np

    from spider.backends import open_robot

    if opts.backend == "sim":
        return open_robot("sim", world=world, seed=opts.seed), np.asarray(world.spawn, dtype=float)
    if opts.backend.startswith("udp://"):
        return open_robot(opts.backend, key_file=opts.key), np.zeros(3)
    return open_robot(opts.backend), np.zeros(3)


def execute(opts: RunOptions, source: Any = None, echo=print) -> tuple[Path, dict]:
    """Build the stack, run the loop, write the outputs; returns (out dir, metrics).

    ``source``: a command source (teleop passes the keyboard); by default the command file or route.
    """
    import time

    import numpy as np

    from gait.engine import GaitEngine
    from gait.params import gait_params_from
    from slam import SlamConfig, SlamEngine
    from spider.command_source import ScriptSource
    from spider.errors import ConfigError
    from spider.loop import ControlLoop, LoopConfig
    from spider.outputs import MAP_RESOLUTION_M, write_outputs
    from spider.progress import Progress, summary_lines
    from spider.recorder import make_recorder
    from spider.slam_runner import make_slam_runner
    from spider.viz import NullViewer, RerunViewer

    sim = opts.backend == "sim"
    if not sim and opts.world is not None:
        raise ConfigError("--world applies to the sim backend only")
    world_name = opts.world or DEFAULT_WORLD
    # everything that can be wrong is checked before the robot starts
    if sim:
        from spider_sim.world import load_world

        world = load_world(world_name)
    if source is None and opts.commands:
        source = ScriptSource.from_file(opts.commands)
    elif source is None:
        if opts.route is None and not sim:
            raise ConfigError("on the robot, give --commands FILE or --route NAME (the built-in routes are written for the sim worlds)")
        source = ScriptSource.from_route(opts.route or default_route(world_name))
    duration_s = opts.duration_s if opts.duration_s is not None else getattr(source, "end_s", float("inf"))
    if not duration_s > 0:
        raise ConfigError(f"--duration must be > 0 s, got {duration_s}")
    out_dir = Path(opts.out) if opts.out is not None else default_out_dir()
    robot, spawn = open_backend(opts, world if sim else None)
    threaded = opts.realtime or not sim
    desc = robot.description
    params = gait_params_from(desc.gait_defaults, desc.stance_foot_radius_m, desc.stance_body_height_m, desc.foot_radius_m)
    gait = GaitEngine(desc.geometry(), params)
    slam_config = SlamConfig.for_lidar_360()
    runner = make_slam_runner(SlamEngine(slam_config, initial_pose=spawn), threaded=threaded)
    truth_grid = world.grid if sim else None
    viewer = RerunViewer(desc, rrd_path=opts.rrd, spawn=opts.viz, truth_grid=truth_grid) if (opts.rrd or opts.viz) else NullViewer()
    progress = Progress(duration_s, enabled=opts.progress)
    pace = "wall" if not sim else ("realtime" if opts.realtime else "sim")
    loop_cfg = LoopConfig(duration_s=duration_s, pace=pace)
    recorder = make_recorder(opts.record, description=desc, world=world_name if sim else None, spawn=spawn, seed=opts.seed,
                             rate_hz=loop_cfg.rate_hz)
    loop = ControlLoop(robot, gait, source, runner, viewer, recorder, progress, spawn, loop_cfg)
    try:
        record = loop.run()
    finally:
        progress.close()
        robot.close()
        recorder.close()
    t0, cpu0 = time.perf_counter(), time.process_time()
    runner.finish()
    stamps, poses = runner.engine.trajectory()
    slam_map = runner.engine.occupancy_map(MAP_RESOLUTION_M) if len(stamps) else None
    finish_s, finish_cpu_s = time.perf_counter() - t0, time.process_time() - cpu0
    truth = np.asarray(record.truth_at_scan).reshape(-1, 3) if sim else None
    viewer.final(record.t_end, slam_map, poses, truth)
    viewer.close()
    wall_s = record.wall_s + finish_s
    st = record.stages
    run_metrics = {
        "sim_s": round(record.sim_s, 6),
        "wall_s": round(wall_s, 3),
        "rtf": record.sim_s / wall_s if wall_s > 0 else None,
        "cpu_s": round(record.cpu_s + finish_cpu_s, 3),
        "scans": len(record.scan_stamps),
        "scans_mapped": len(stamps),
        "dropped_scans": runner.dropped,
        "loop_closures": runner.loop_closures,
        "distance_m": round(loop.distance_m, 4),
        "falls": record.falls,
        "ticks": record.ticks,
        "tick_overruns": record.overruns if pace != "sim" else None,
        "ik_clamped_ticks": int(getattr(gait, "ik_clamped_ticks", 0)),
        "interrupted": record.interrupted,
        "stage_wall_s": {**{k: round(v, 4) for k, v in asdict(st).items()}, "slam_engine": round(runner.busy_s, 4), "slam_finish": round(finish_s, 4)},
    }
    config = {
        "backend": opts.backend,
        "world": world_name if sim else None,
        "world_yaml": str(world.yaml_path) if sim else None,
        "spawn": spawn.tolist(),
        "seed": opts.seed,
        "source": getattr(source, "name", type(source).__name__),
        "commands": [f"{c.t_s:g} {c.command}" for c in getattr(source, "commands", [])],
        "duration_s": duration_s,
        "rate_hz": loop_cfg.rate_hz,
        "pace": pace,
        "slam_runner": "threaded" if threaded else "in-step",
        "slam": slam_config.to_dict(),
        "gait": asdict(params),
        "description": str(desc.source) if desc.source else None,
        "out": str(out_dir),
        "rrd": str(opts.rrd) if opts.rrd else None,
        "viz": opts.viz,
        "record": str(opts.record) if opts.record else None,
        "command_line": sys.argv,
    }
    metrics = write_outputs(
        out_dir, slam_stamps=stamps, slam_poses=poses, slam_map=slam_map,
        scan_stamps=np.asarray(record.scan_stamps), odom_poses=np.asarray(record.odom_at_scan).reshape(-1, 3),
        truth_poses=truth, truth_map=truth_grid, run_metrics=run_metrics, config=config,
    )
    if echo is not None:
        for line in summary_lines(metrics, str(out_dir)):
            echo(line)
    return out_dir, metrics


def run(args: argparse.Namespace) -> int:
    execute(options_from_args(args))
    return 0
