"""`spider pair`: make a new link key file and say how to put the same file on the robot."""

from __future__ import annotations

import argparse

HELP = "generate a link key file (the shared secret of station and robot) and print its fingerprint"
EXAMPLES = """examples:
  spider pair                                  # new key at ~/.config/spider/link.key (refuses to overwrite)
  spider pair --force                          # replace it (re-pair: the robot needs the new copy)
  spider pair --out robot1.key --robot pi@robot1.local

The file holds 32 random bytes as 64 hex digits, mode 0600. Both ends need the same file:
copy it to the robot, then `spider serve` there and `spider run`, `spider teleop` or `spider station`
with `--backend udp://ROBOT:7770` here print the same fingerprint ("key ..."). Over udp:// a --key
file that does not exist is an error (it is never made there: a new key could not match the robot's).
"""

ROBOT_KEY = ".config/spider/link.key"  # where `spider serve` looks by default, relative to the robot user's home


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from spider.cli.inputs import OUTPUT_FILE

    parser.add_argument("--out", type=OUTPUT_FILE, default=None, metavar="FILE",
                        help="key file to write (default $SPIDER_LINK_KEY, else ~/.config/spider/link.key)")
    parser.add_argument("--force", action="store_true", help="replace an existing key file")
    parser.add_argument("--robot", default="pi@robot.local", metavar="USER@HOST",
                        help="the robot's ssh address, for the copy command printed (default pi@robot.local)")


def copy_instructions(path: str, robot: str) -> str:
    """Shell lines that put ``path`` on the robot at its default key location, private (scp -p keeps 0600)."""
    return (f"  ssh {robot} 'mkdir -p -m 700 ~/.config/spider'\n"
            f"  scp -p {path} {robot}:{ROBOT_KEY}")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from spider.link.keys import create_key, default_key_path, fingerprint

    path = Path(args.out).expanduser() if args.out else default_key_path()
    key = create_key(path, overwrite=args.force)
    print(f"spider pair: wrote {path} (mode 0600, key {fingerprint(key)})")
    print(f"copy it to the robot:\n{copy_instructions(str(path), args.robot)}")
    if args.out:
        print(f"then use it here with --key {path} (or SPIDER_LINK_KEY={path})")
    print(f"on the robot, `spider serve` then prints key {fingerprint(key)}: the same fingerprint means paired")
    return 0
