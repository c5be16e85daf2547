"""`spider teleop`: drive the robot from the keyboard (teleop_twist_keyboard keys), same loop and outputs as `spider run`."""

from __future__ import annotations

import argparse

from spider.cli.run import add_run_arguments
from spider.runtime.keyboard import HELP as KEYS_HELP

HELP = "drive the robot from the keyboard (keys as ROS teleop_twist_keyboard), live map in Rerun with --viz"
EXAMPLES = f"""keys:
{KEYS_HELP}

examples:
  spider teleop --viz                      # the sim (room world), Rerun viewer live
  spider teleop --world office --rrd drive.rrd --out runs/drive
  spider teleop --backend udp://192.168.1.50:7770 --viz
The run ends with Ctrl-C (or Ctrl-D); then the map, trajectories and metrics are written as by `spider run`.
SIGTERM or SIGHUP (a kill, a closed SSH session) end it the same way, with exit code 128 + the signal's number.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_run_arguments(parser)
    parser.add_argument("--duration", type=float, default=None, help="end after this many robot seconds (default: at Ctrl-C)")


def run(args: argparse.Namespace) -> int:
    from spider.robot.lifecycle import deferred
    from spider.runtime.command_source import KeyboardSource, TerminalKeys
    from spider.session.options import RunOptions
    from spider.session.session import execute
    from spider.observers.progress import summary_lines

    opts = RunOptions(
        backend=args.backend, world=args.world, duration_s=args.duration if args.duration else float("inf"), seed=args.seed,
        out=args.out, rrd=args.rrd, viz=args.viz, realtime=True, record=args.record, key=args.key, progress=False,
        description=args.description, lidar_port=args.lidar_port, no_lidar=args.no_lidar,
        shadow=args.shadow, shadow_description=args.shadow_description, adapt=args.adapt,
    )
    print(help_text(), end="", flush=True)  # before raw mode: the terminal still turns "\n" into "\r\n"
    keys = TerminalKeys()  # raw mode until the run ends
    try:
        out_dir, metrics = execute(opts, persons=[KeyboardSource(keys, echo=keys.status_line)], echo=None, scripted=False)
    finally:
        with deferred(insistent_raises=False):  # the terminal is restored whatever signal comes
            keys.close()
    for line in summary_lines(metrics, str(out_dir)):
        print(line)
    return 0


def help_text() -> str:
    """What `spider teleop` prints before it reads keys, one line per row of the key table."""
    return "spider teleop: keys\n" + KEYS_HELP + "\n"
