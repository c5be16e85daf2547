"""Picture of a run for the README: trajectory.png of a run (spider/session/trajectory_figure.py), redrawn from its folder.

    .venv/bin/python scripts/plot_run.py RUN_DIR [--out docs/default_run.png] [--world room]
    .venv/bin/python scripts/plot_run.py --run-default     # runs `spider run` defaults, then plots

Every run writes the same figure as trajectory.png; this redraws it from a run folder (another world's walls
with --world).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from slam.map_io import read_map
from slam.tum import read_tum
from spider.session.outputs import write_figure


def read_tum_poses(path: Path) -> np.ndarray | None:
    """(N, 3) poses from a TUM file; None when the file is missing (a real-robot run has no truth)."""
    return read_tum(path)[1] if path.is_file() else None


def plot_run(run_dir: Path, out: Path, world: str | None = None) -> Path:
    """Write the PNG of a finished run folder (the figure every run writes as trajectory.png); returns its path."""
    config = json.loads((run_dir / "config.json").read_text()) if (run_dir / "config.json").exists() else {}
    metrics = json.loads((run_dir / "metrics.json").read_text()) if (run_dir / "metrics.json").exists() else {}
    truth = None
    world_yaml = world or config.get("world_yaml")
    if world_yaml:
        from spider_sim.worlds.world import load_world

        truth = load_world(world_yaml).grid
    out.parent.mkdir(parents=True, exist_ok=True)
    odom = read_tum_poses(run_dir / "odometry.tum")
    write_figure(out, read_map(run_dir / "map.yaml"), truth, read_tum_poses(run_dir / "trajectory.tum"),
                 odom if odom is not None else np.zeros((0, 3)), read_tum_poses(run_dir / "ground_truth.tum"), metrics, config)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path, nargs="?")
    parser.add_argument("--out", type=Path, default=Path("docs/default_run.png"))
    parser.add_argument("--world", default=None, help="world for the ground-truth walls (default: from config.json)")
    parser.add_argument("--run-default", action="store_true", help="run the built-in default first (spider run, no options)")
    args = parser.parse_args()
    if args.run_default:
        from spider.session.options import RunOptions
        from spider.session.session import execute

        tmp = Path(tempfile.mkdtemp(prefix="spider-default-"))
        run_dir, _ = execute(RunOptions(out=tmp / "run"), echo=lambda s: print(s, file=sys.stderr))
    elif args.run_dir is None:
        parser.error("give RUN_DIR or --run-default")
    else:
        run_dir = args.run_dir
    print(plot_run(run_dir, args.out, args.world))
    return 0


if __name__ == "__main__":
    sys.exit(main())
