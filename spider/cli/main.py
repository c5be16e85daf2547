"""The `spider` command: thin argparse front, one module per subcommand in spider/cli/.

Each command module defines ``HELP`` (one line), ``EXAMPLES`` (worked examples for --help),
``add_arguments(parser)`` and ``run(args) -> int``; heavy imports happen inside ``run``.

An error of ours (a ``SpiderError``, or a ``ValueError`` raised by the project's own code: gait
and slam are libraries and raise ValueError) ends the command with one ``spider CMD: error: ...``
line on stderr and exit code 2, no traceback; ``SPIDER_TRACEBACK=1`` shows it anyway. Anything
else (a bug) keeps its traceback. A value argparse refuses (spider/cli/inputs.py checks files, folders,
addresses and backends while parsing) is the same one line, ``spider CMD: error: argument --FLAG: ...``;
the usage is in ``--help``.

Every command runs inside ``spider.robot.lifecycle.stop_signals()``: SIGINT, SIGTERM and SIGHUP end it
the way Ctrl-C does (its interrupt path writes the outputs, the servos are powered down), then it
exits with 128 + the signal's number (130, 143, 129, as a shell reports them) after one line on
stderr, ``spider CMD: interrupted by SIGTERM``.

Exit codes: 0 done; 2 bad input (nothing started); 3 `spider run --goal`: the goal was not reached
(failed with a reason, or still under way at --duration); 4 localised on a map that does not match the place
(`spider run --map`, `spider localize`: outputs written, metrics.json localization.map_mismatch);
128 + n a stop signal n (130 SIGINT / Ctrl-C, 143 SIGTERM, 129 SIGHUP: outputs written).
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


class _Parser(argparse.ArgumentParser):
    """argparse with the project's one-line error (no usage block before it); subcommands inherit it."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="spider", description="Spider twin: 8-legged robot, its MuJoCo twin, gait and SLAM.")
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
    from spider.cli.inputs import join_negative_values

    parser = build_parser()
    args = parser.parse_args(join_negative_values(sys.argv[1:] if argv is None else list(argv)))
    if args.command is None:
        parser.print_help()
        return 2
    from spider.robot.lifecycle import stop_signals

    with stop_signals():
        return _run_command(args)


def _run_command(args: argparse.Namespace) -> int:
    """The command's exit code; a stop signal's 128 + n when one ended (or arrived during) the command."""
    from spider.robot.lifecycle import signals_received, stop_exit_code, stop_signal

    try:
        code = int(args._module.run(args) or 0)
    except (SpiderError, ValueError) as exc:
        if not is_our_error(exc) or os.environ.get("SPIDER_TRACEBACK"):
            raise
        print(f"spider {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # the command had no interrupt path there, or a second signal cut its outputs short
        again = " again: the outputs may be incomplete" if signals_received() > 1 else ""
        print(f"spider {args.command}: interrupted by {stop_signal() or 'SIGINT'}{again}", file=sys.stderr, flush=True)
        return stop_exit_code() or 130
    if stop_signal() is not None:  # its interrupt path wrote the outputs
        print(f"spider {args.command}: interrupted by {stop_signal()}", file=sys.stderr, flush=True)
        return stop_exit_code() or 130
    return code


if __name__ == "__main__":
    sys.exit(main())
