"""The `spider` command: ``main`` parses and dispatches; one thin module per subcommand.

Each subcommand module defines ``HELP``, ``EXAMPLES``, ``add_arguments(parser)`` and ``run(args)``;
it parses flags and calls the session, the station, the estimators or the evaluation.

``warmup`` is not a command: ``python -m spider.cli.warmup`` (dev.py runs it after an install) runs
short jobs through ``main`` so that every numba kernel is in its on-disk cache before the first run.
"""
