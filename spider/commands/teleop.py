"""`spider teleop`: drive the robot from the keyboard (teleop_twist_keyboard keys), same loop and outputs as `spider run`."""

from __future__ import annotations

import argparse
from pathlib import Path

from spider.teleop_keys import HELP as KEYS_HELP

HELP = "drive the robot from the keyboard (keys as ROS teleop_twist_keyboard), live map in Rerun with --viz"
EXAMPLES = f"""keys:
{KEYS_HELP}

examples:
  spider teleop --viz                      # the sim (room world), Rerun viewer live
  spider teleop --world office --rrd drive.rrd --out runs/drive
  spider teleop --backend udp://192.168.1.50:7770 --viz
The run ends with Ctrl-C (or Ctrl-D); then the map, trajectories and metrics are written as by `spider run`.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backend", default="sim", help="sim, real or udp://HOST:PORT (default: sim)")
    parser.add_argument("--world", default=None, help="sim world: built-in name or a map YAML (default: room)")
    parser.add_argument("--seed", type=int, default=0, help="seed of everything random in the sim (default 0)")
    parser.add_argument("--duration", type=float, default=None, help="end after this many robot seconds (default: at Ctrl-C)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: ./runs/<timestamp>/)")
    viz = parser.add_mutually_exclusive_group()
    viz.add_argument("--rrd", type=Path, default=None, help="record a Rerun file")
    viz.add_argument("--viz", action="store_true", help="open the Rerun viewer live")
    parser.add_argument("--record", type=Path, default=None, help="msgpack log for `spider slam`")
    parser.add_argument("--key", default=None, help="link key file for udp:// (default ~/.config/spider/link.key)")


def run(args: argparse.Namespace) -> int:
    from spider.command_source import KeyboardSource, TerminalKeys
    from spider.commands.run import RunOptions, execute

    opts = RunOptions(
        backend=args.backend, world=args.world, duration_s=args.duration if args.duration else float("inf"), seed=args.seed,
        out=args.out, rrd=args.rrd, viz=args.viz, realtime=True, record=args.record, key=args.key,
    )
    from spider.progress import summary_lines

    print(f"spider teleop: keys\n{KEYS_HELP}", flush=True)
    keys = TerminalKeys()  # raw mode until the run ends
    try:
        out_dir, metrics = execute(opts, source=KeyboardSource(keys), echo=None)
    finally:
        keys.close()
    for line in summary_lines(metrics, str(out_dir)):
        print(line)
    return 0
