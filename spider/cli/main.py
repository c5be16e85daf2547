"""The `spider` command: thin argparse front, one module per subcommand in spider/cli/.

Each command module defines ``HELP`` (one line), ``EXAMPLES`` (worked examples for --help),
``add_arguments(parser)`` and ``run(args) -> int``; heavy imports happen inside ``run``.

An error of ours (a ``SpiderError``, or a ``ValueError`` raised by the project's own code: gait
and slam are libraries and raise ValueError) ends the command with one ``spider CMD: error: ...``
line on stderr and exit code 2, no traceback; ``SPIDER_TRACEBACK=1`` shows it anyway. Anything
else (a bug) keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from spider.errors import SpiderError

COMMANDS = {
    "run": "spider.cli.run",
    "teleop": "spider.cli.teleop",
    "slam": "spider.cli.slam",
    "localize": "spider.cli.localize",
    "serve": "spider.cli.serve",
    "calibrate": "spider.cli.calibrate",
    "sweep": "spider.cli.sweep",
    "pair": "spider.cli.pair",
    "station": "spider.cli.station",
    "eval": "spider.cli.eval",
    "repertoire": "spider.cli.repertoire",
    "adapt": "spider.cli.adapt",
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


OUR_PACKAGES = ("spider", "gait", "slam", "nav", "se2", "spider_sim", "spider_real")


def is_our_error(exc: BaseException) -> bool:
    """A SpiderError, or a ValueError raised (innermost frame) in one of the project's packages."""
    if isinstance(exc, SpiderError):
        return True
    if not isinstance(exc, ValueError):
        return False
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    module = str(tb.tb_frame.f_globals.get("__name__", ""))
    return module.split(".")[0] in OUR_PACKAGES


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args._module.run(args) or 0)
    except (SpiderError, ValueError) as exc:
        if not is_our_error(exc) or os.environ.get("SPIDER_TRACEBACK"):
            raise
        print(f"spider {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"spider {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
