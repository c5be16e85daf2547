"""`spider serve`: host the real robot (or the sim) on UDP for the paired station (runs on the Pi)."""

from __future__ import annotations

import argparse
import json
import socket
import sys

HELP = "host a backend (the real robot on the Pi, or the sim) on UDP for the paired station"
EXAMPLES = """examples:
  spider serve                                   # on the Pi: real robot on 0.0.0.0:7770, key ~/.config/spider/link.key
  spider serve --backend sim --bind 127.0.0.1:7770   # the twin (room world, as run and station) behind the link
  spider serve --lidar-port /dev/ttyAMA0 --power-down-after 3
  # then on the station: spider run --backend udp://ROBOT:7770   (same key file on both ends: docs/robot.md)

Every datagram is signed with the shared key (created on first use); unsigned, wrongly signed,
replayed, malformed or out-of-range datagrams are dropped and counted. No valid command for
--hold-after seconds: the robot holds; for --power-down-after: it sits down and switches off, and
stays off until the station sends power off, then on. Ctrl-C, SIGTERM or SIGHUP powers the servos off
and ends it with exit code 128 + the signal's number.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from spider.cli.inputs import WORLD, host_port
    from spider.session.options import DEFAULT_WORLD

    parser.add_argument("--backend", choices=("real", "sim"), default="real", help="what to host (default: real)")
    parser.add_argument("--bind", type=host_port("0.0.0.0"), default=("0.0.0.0", 7770), help="HOST:PORT to listen on (default 0.0.0.0:7770; port 0: any free)")
    parser.add_argument("--key", default=None, help="link key file (default ~/.config/spider/link.key, created with mode 0600 if missing)")
    parser.add_argument("--world", type=WORLD, default=None, help=f"sim world: built-in name or map YAML (sim only; default {DEFAULT_WORLD}, as run and station)")
    parser.add_argument("--seed", type=int, default=0, help="sim seed (default 0)")
    parser.add_argument("--lidar-port", default="/dev/ttyUSB0", help="RPLidar serial port (real only; default /dev/ttyUSB0)")
    parser.add_argument("--no-lidar", action="store_true", help="run the real robot without its lidar")
    parser.add_argument("--description", default=None, help="robot description YAML (default models/spider.yaml)")
    parser.add_argument("--hold-after", type=float, default=0.5, help="hold after this long without a valid command [s] (default 0.5)")
    parser.add_argument("--power-down-after", type=float, default=2.0, help="sit down and power off after this long [s] (default 2)")
    parser.add_argument("--sit-down", type=float, default=1.0, help="duration of the sit-down before power off [s] (default 1; 0: off at once)")
    parser.add_argument("--rate", type=float, default=50.0, help="tick rate [Hz] (default 50)")
    parser.add_argument("--max-clock-skew", type=float, default=60.0, help="accept a sender's first datagram only this close to our wall clock [s] (default 60)")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds (default: run until stopped)")


def run(args: argparse.Namespace) -> int:
    from spider.session.backends import open_robot
    from spider.robot.description import load_description
    from spider.errors import ConfigError
    from spider.link.keys import fingerprint, load_key
    from spider.link.server import LinkServer
    from spider.link.watchdog import WatchdogConfig
    from spider.robot.lifecycle import deferred, powered_down_on_exit, stop_signal

    try:
        watchdog = WatchdogConfig(args.hold_after, args.power_down_after, args.sit_down)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    if args.backend == "real" and args.world is not None:
        raise ConfigError("--world applies to --backend sim only")
    from spider.link.address import check_bindable
    from spider.session.options import DEFAULT_WORLD

    check_bindable(*args.bind, socket.SOCK_DGRAM, flag="--bind")  # the port is free and the address ours, before the robot opens
    key = load_key(args.key)
    desc = load_description(args.description)
    if args.backend == "sim":
        robot = open_robot("sim", seed=args.seed, description=desc, world=args.world or DEFAULT_WORLD)
    else:
        robot = open_robot("real", description=desc, lidar_port=None if args.no_lidar else args.lidar_port)
    with powered_down_on_exit(robot):
        server = LinkServer(robot, key, args.bind, watchdog=watchdog, rate_hz=args.rate,
                            max_clock_skew_s=args.max_clock_skew, backend_name=args.backend)
        host, port = server.address
        where = f" in world {args.world or DEFAULT_WORLD}" if args.backend == "sim" else ""
        print(f"spider serve: {args.backend} robot{where} on udp://{host}:{port} (key {fingerprint(key)})", flush=True)
        from spider.session.realtime import prepare_wall_clock_process, realtime_priority

        prepare_wall_clock_process()  # the link's tick follows the wall clock as the station's loop does
        try:
            # a stop signal is recorded, not raised mid-tick, and the loop ends after the tick in progress, as
            # `spider run`'s does: raised, it could land in a C callback (numba's compiler calls back into
            # Python) that swallows the exception, and the server would serve on (seen in CI)
            with realtime_priority() as got, deferred():
                print(f"spider serve: loop thread {got}", file=sys.stderr, flush=True)
                server.serve(args.duration, should_stop=lambda: stop_signal() is not None)
        finally:  # a stop signal unwinds to here (spider/robot/lifecycle.py); the summary is not cut short
            with deferred():
                server.close()
                status = server.status()
                summary = {k: status[k] for k in ("rx", "applied", "trips", "scans", "overruns", "send_errors")}
                print("spider serve: stopped " + json.dumps(summary), file=sys.stderr, flush=True)
    return 0
