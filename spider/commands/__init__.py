"""Subcommands of the `spider` CLI, one module each (see spider/cli.py)."""
