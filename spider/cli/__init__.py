"""The `spider` command: ``main`` parses and dispatches; one thin module per subcommand.

Each subcommand module defines ``HELP``, ``EXAMPLES``, ``add_arguments(parser)`` and ``run(args)``;
it parses flags and calls the session, the station, the estimators or the evaluation.
"""
