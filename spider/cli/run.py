"""`spider run`: the closed loop (commands -> gait -> robot -> lidar -> SLAM) on any backend, with outputs."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from spider.cli.inputs import BACKEND, OUTPUT_DIR, WORLD, text_input
from spider.session.options import DEFAULT_WORLD, RunOptions

HELP = "run the robot: commands -> gait -> robot -> lidar -> SLAM; writes map, trajectories and metrics"
EXAMPLES = """examples:
  spider run                                   # built-in default: sim, room world, route room_loop, 60 s
  spider run --duration 30 --out runs/short    # shorter, into a folder of your choice
  spider run --world office --route office_loop --rrd run.rrd
  spider run --commands my_route.txt --viz --realtime
  spider run --backend real --commands walk.txt   # the robot: paced by the wall clock
  spider run --record run.msgpack && spider slam run.msgpack --out replay
  spider run --backend real --lidar-port /dev/ttyAMA0 --commands walk.txt --description my_spider.yaml
  spider run --world office --goal 14.5,7.5        # walk there on the live SLAM map, then end
  spider run --world office --explore --duration 600   # map the unknown world, return to the start
  spider run --world office --map runs/office/map.yaml  # localise on a saved map instead of mapping
  spider run --world office --map runs/office/map.yaml --global   # ... not knowing where it starts

command file lines: 't vx vy wz' or 't WORD [SPEED]' (forward backward rotate_left rotate_right
stop power_on power_off), 't goto X Y [YAW]' and 't explore' (for the navigator), '#' comments;
each command is held until the next line (a gait line cancels the file's own goto/explore still
under way). Exit codes: 0 done, 2 bad input (one line on stderr), 3 the --goal was not reached
(failed: in an obstacle, unreachable, no progress; or --duration ran out), 4 localised on a map that
does not match (--map). Ctrl-C, SIGTERM and SIGHUP end the run early: the outputs are written
(metrics.json "interrupted" names the signal) and the exit code is 128 + the signal's number. On the
real backend the servos are powered down however the run ends.
"""

def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_run_arguments(parser)
    src = parser.add_mutually_exclusive_group()
    src.add_argument("--commands", type=text_input("a command file (text lines 't command')"), default=None, help="command file to drive the robot")
    src.add_argument("--route", default=None, help="built-in route (default: the world's own, room_loop in room, office_loop in office)")
    parser.add_argument("--duration", type=float, default=None, help="robot seconds to run (default: until the last command line)")
    parser.add_argument("--realtime", action="store_true", help="hold the sim to the wall clock (SLAM then runs beside the loop)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    from spider.session import nav_setup
    from spider.cli.localize import add_map_arguments

    nav_setup.add_arguments(parser)
    add_map_arguments(parser)


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags `spider run` and `spider teleop` share: backend, world, seed, outputs, viewer, log, link key."""
    parser.add_argument("--backend", type=BACKEND, default="sim", help="sim, real or udp://HOST:PORT (default: sim)")
    parser.add_argument("--world", type=WORLD, default=None, help=f"sim world: built-in name or a map YAML (default: {DEFAULT_WORLD})")
    parser.add_argument("--seed", type=int, default=0, help="seed of everything random in the sim (default 0)")
    parser.add_argument("--out", type=OUTPUT_DIR, default=None, help="output folder (default: ./runs/<timestamp>/)")
    viz = parser.add_mutually_exclusive_group()
    viz.add_argument("--rrd", type=Path, default=None, help="record a Rerun file (headless)")
    viz.add_argument("--viz", action="store_true", help="open the Rerun viewer live")
    parser.add_argument("--record", type=Path, default=None,
                        help="record the run for `spider slam` / `spider localize`, by suffix: .mcap (MCAP, ROS 2 messages for Foxglove) "
                             "or .msgpack (the older spider log): scans, odometry, commands and (sim) ground truth")
    parser.add_argument("--key", default=None, help="link key file for udp:// (default ~/.config/spider/link.key)")
    parser.add_argument("--description", type=Path, default=None, help="robot description YAML for sim and real (default models/spider.yaml)")
    parser.add_argument("--lidar-port", default=None, help="RPLidar serial port (real only; default /dev/ttyUSB0)")
    parser.add_argument("--no-lidar", action="store_true", help="run the real robot without its lidar")
    add_shadow_arguments(parser)


def add_shadow_arguments(parser: argparse.ArgumentParser) -> None:
    """--shadow / --no-shadow, --shadow-description and --adapt (`spider run`, `spider teleop`, `spider station`)."""
    shadow = parser.add_mutually_exclusive_group()
    shadow.add_argument("--shadow", dest="shadow", action="store_true", default=None,
                        help="run the shadow twin: a nominal twin fed the same joint targets, alarms on damage, slip, "
                             "collision (default: on for real and udp://, off for sim)")
    shadow.add_argument("--no-shadow", dest="shadow", action="store_false", help="no shadow twin")
    parser.add_argument("--shadow-description", type=Path, default=None,
                        help="the shadow's nominal robot description (default models/spider.yaml; its faults are ignored)")
    parser.add_argument("--adapt", action="store_true",
                        help="take the shadow twin's offers on its own: a diagnosis naming a leg's fault makes the gait "
                             "walk without that leg (LegLost); needs the shadow")


def options_from_args(args: argparse.Namespace) -> RunOptions:
    return RunOptions(
        backend=args.backend, world=args.world, commands=args.commands, route=args.route, duration_s=args.duration,
        seed=args.seed, out=args.out, rrd=args.rrd, viz=args.viz, realtime=args.realtime, record=args.record,
        progress=not args.quiet, key=args.key, description=args.description, lidar_port=args.lidar_port,
        no_lidar=args.no_lidar, shadow=args.shadow, shadow_description=args.shadow_description,
        adapt=args.adapt,
    )


def run(args: argparse.Namespace) -> int:
    """`spider run`: maps (SLAM) or, with --map, localises; with a navigator when --goal/--explore or
    goto/explore lines ask for one."""
    from spider.session import nav_setup
    from spider.robot.description import load_description
    from spider.robot.lifecycle import deferred
    from spider.session.session import build

    opts = options_from_args(args)
    threaded = opts.realtime or opts.backend != "sim"
    estimator = localizer_for(args, opts, threaded)  # checked before the robot starts
    nav, task = nav_setup.make_navigation(args, load_description(opts.description), threaded=threaded,
                                        commands_use_nav=_script_uses_navigation(opts))
    persons: list = []
    if nav is not None:
        persons = [task] if task is not None else []
        if task is None and opts.duration_s is None:
            persons.append(_ScriptThenNavigation(nav, _script_end_s(opts)))
            opts.duration_s = float("inf")  # until the last line is done and the navigator has finished
    session = build(opts, persons=persons, navigator=nav, estimator=estimator)
    ev = nav_setup.attach_navigation(session, nav) if nav is not None else None
    if estimator is not None and (opts.rrd or opts.viz):
        from spider.observers.localization_viz import LocalizationViz

        session.stream.attach(LocalizationViz(estimator.latest_map))  # logs into the run's recording
    record = _run_loop(session, wall_clock=threaded, mapping=estimator is None)  # a stop signal ends it early
    with deferred():  # and, arriving from now on, does not cost the outputs (spider/robot/lifecycle.py)
        return _write_run(args, session, record, nav, task, ev, estimator)


def _write_run(args: argparse.Namespace, session: Any, record: Any, nav: Any, task: Any, ev: Any, estimator: Any) -> int:
    """Metrics (navigation, localisation) and the outputs -> the exit code (spider/cli/main.py)."""
    import numpy as np

    from spider.session import nav_setup
    from spider.session.session import collect, write

    run_metrics, config = collect(session, record)
    if nav is not None:
        run_metrics.update(nav_setup.navigation_metrics(nav, ev))
    if estimator is not None:
        from spider.session.metrics import localization_metrics

        stamps, poses = session.trajectory
        truth = np.asarray(record.truth_at_scan).reshape(-1, 3) if session.world is not None else None
        run_metrics["localization"] = localization_metrics(estimator, stamps, poses, _truth_at(record, stamps, truth))
        config["localization"] = {"map": str(args.map), "global": bool(args.global_), "initial_pose": args.initial_pose}
    write(session, record, run_metrics, config)
    from spider.cli.localize import EXIT_MAP_MISMATCH

    if run_metrics.get("localization", {}).get("map_mismatch"):
        return EXIT_MAP_MISMATCH
    return nav_setup.exit_code(nav, task, run_metrics)  # documented in spider/cli/main.py


def _run_loop(session: Any, wall_clock: bool, mapping: bool) -> Any:
    """``session.run()``; a loop that follows the wall clock first gets the station's real-time measures
    (spider/session/realtime.py: matcher compiled before the first scan, heap frozen, 1 ms GIL switches, the
    loop's thread at real-time priority when allowed). A sim run in step needs none of them."""
    if not wall_clock:
        return session.run()
    from spider.session.realtime import prepare_wall_clock_process, realtime_priority, warm_up_slam

    if mapping:
        warm_up_slam()
    prepare_wall_clock_process()
    with realtime_priority() as got:
        session.extra_config["loop_thread"] = got
        return session.run()


def _truth_at(record: Any, stamps: Any, truth: Any) -> Any:
    """Ground truth (N, 3) at the estimator's stamps (the loop records it at every scan), or None."""
    import numpy as np

    if truth is None or not len(truth) or not len(stamps):
        return None
    scan_t = np.asarray(record.scan_stamps)
    idx = np.clip(np.searchsorted(scan_t, stamps), 0, len(scan_t) - 1)
    return truth[idx] if np.allclose(scan_t[idx], stamps) else None


def localizer_for(args: argparse.Namespace, opts: RunOptions, threaded: bool) -> Any:
    """The localisation runner for --map (None without it); ConfigError for a bad map, pose or flag mix."""
    import numpy as np

    from spider.errors import ConfigError

    if getattr(args, "map", None) is None:
        if getattr(args, "initial_pose", None) or getattr(args, "global_", False):
            raise ConfigError("--initial-pose and --global need --map MAP.yaml")
        return None
    from spider.cli.localize import parse_pose
    from spider.estimators.localization_runner import localizer_from_options

    if args.initial_pose:
        start = parse_pose(args.initial_pose)
    elif opts.backend == "sim":
        from spider.session.backends import load_sim_world

        start = np.asarray(load_sim_world(opts.world or DEFAULT_WORLD).spawn, dtype=float)
    else:
        start = np.zeros(3)
    return localizer_from_options(args.map, start, args.global_, threaded, opts.seed)


def _script_commands(opts: RunOptions) -> list:
    from spider.runtime.command_file import load_command_file
    from spider.runtime.command_source import route_path

    if opts.commands is not None:
        return load_command_file(opts.commands)
    if opts.route is not None:
        return load_command_file(route_path(opts.route))
    return []


def _script_uses_navigation(opts: RunOptions) -> bool:
    """The command file or route has `goto` / `explore` lines."""
    from spider.runtime.vocabulary import Explore, Goal

    return any(isinstance(c.command, (Goal, Explore)) for c in _script_commands(opts))


def _script_end_s(opts: RunOptions) -> float:
    commands = _script_commands(opts)
    return commands[-1].t_s if commands else 0.0


class _ScriptThenNavigation:
    """Ends a command-file run with goto/explore lines once its last line has come and the navigator is idle."""

    name = "script-end"

    def __init__(self, navigator: Any, end_s: float) -> None:
        self.navigator, self.end_s, self._t = navigator, float(end_s), 0.0

    def command(self, t: float) -> None:
        self._t = t
        return None

    @property
    def done(self) -> bool:
        return self._t > self.end_s + 0.5 and not self.navigator.active
