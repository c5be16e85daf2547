"""The `spider` command: thin argparse front, one module per subcommand in spider/commands/.

Each command module defines ``HELP`` (one line), ``EXAMPLES`` (worked examples for --help),
``add_arguments(parser)`` and ``run(args) -> int``; heavy imports happen inside ``run``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from spider.errors import SpiderError

COMMANDS = {
    "run": "spider.commands.run",
    "teleop": "spider.commands.teleop",
    "slam": "spider.commands.slam",
    "localize": "spider.commands.localize",
    "serve": "spider.commands.serve",
    "calibrate": "spider.commands.calibrate",
    "sweep": "spider.commands.sweep",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spider", description="Spider twin: 8-legged robot, its MuJoCo twin, gait and SLAM.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue  # command not built yet
        p = sub.add_parser(
            name,
            help=module.HELP,
            description=module.HELP,
            epilog=getattr(module, "EXAMPLES", None),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args._module.run(args) or 0)
    except SpiderError as exc:
        print(f"spider {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"spider {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
