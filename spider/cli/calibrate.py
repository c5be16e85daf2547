"""`spider calibrate`: walk through the 24 servos, nudge each trim from the keyboard, write it back."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any, Callable, Iterable, Iterator

HELP = "calibrate servo trims one servo at a time on the robot (mid/min/max/calibrated, nudge, write)"
EXAMPLES = """examples:
  spider calibrate                         # on the Pi: interactive, one key at a time
  spider calibrate --keys "m+++n--w q"      # scripted: L1 coxa +1.5 deg, L1 femur -1 deg, write, quit
  echo "m]]nw q" | spider calibrate         # keys from stdin work too
  spider calibrate --description my_spider.yaml --step 0.25

keys: m mid, l min (joint lower limit), h max (upper limit), c calibrated (neutral stance),
      + / - trim by --step, ] / [ by 5 steps, 0 zero trim, n (or space) next servo, p previous,
      w write the trims into the description's calibration block, q quit.
Put the robot on a stand: every servo is powered and holds mid while one servo is calibrated.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--description", default=None, help="robot description YAML to calibrate (default models/spider.yaml)")
    parser.add_argument("--keys", default=None, help="scripted key presses instead of the keyboard")
    parser.add_argument("--step", type=float, default=0.5, help="trim step per key press [servo deg] (default 0.5)")


def keyboard() -> Iterator[str]:
    """Single key presses from the terminal (raw mode), or characters from a piped stdin."""
    if not sys.stdin.isatty():
        while True:
            ch = sys.stdin.read(1)
            if not ch:
                return
            yield ch
    import termios
    import tty

    fd = sys.stdin.fileno()
    old = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        while True:
            ch = os.read(fd, 1).decode(errors="replace")
            if ch in ("", "\x03", "\x04"):  # EOF, Ctrl-C, Ctrl-D
                return
            yield ch
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, old)


def calibrate_session(description: str | None, keys: Iterable[str], *, i2c: Any = None, step_deg: float = 0.5,
                      stagger_s: float = 0.15, echo: Callable[[str], None] = print):
    """Open the servo boards (``i2c`` injected in tests), run the key stream, power off; returns the trims."""
    from spider.robot.description import load_description
    from spider_real.calibration import Calibrator
    from spider.robot.lifecycle import powered_down_on_exit
    from spider_real.robot import RealRobot

    desc = load_description(description)
    robot = RealRobot(desc, i2c=i2c, lidar_port=None)
    with powered_down_on_exit(robot):
        return Calibrator(desc, robot.output, step_deg=step_deg, stagger_s=stagger_s, echo=echo).run(keys)


def run(args: argparse.Namespace) -> int:
    keys = iter(args.keys) if args.keys is not None else keyboard()
    calibrate_session(args.description, keys, step_deg=args.step)
    return 0
