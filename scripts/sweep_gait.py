"""Gait parameter sweep with Ray Tune: the same as `spider sweep` (see its --help), runnable as a script.

    .venv/bin/python scripts/sweep_gait.py --samples 32 --out runs/sweep [--address auto]
"""

import sys

from spider.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["sweep", *sys.argv[1:]]))
