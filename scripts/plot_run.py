"""Picture of a run for the README: the SLAM map with the SLAM and the true trajectories (PNG, Pillow only).

    .venv/bin/python scripts/plot_run.py RUN_DIR [--out docs/default_run.png] [--world room]
    .venv/bin/python scripts/plot_run.py --run-default     # runs `spider run` defaults, then plots

Grey: the world's walls (ground truth raster); black: occupied cells of the SLAM map; light:
free space SLAM saw; green (wide, underneath): true trajectory; blue: SLAM trajectory; circle: start.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from slam.map_io import GridMap, read_map
from slam.tum import read_tum

SCALE = 4  # output pixels per 5 cm cell


def read_tum_xy(path: Path) -> np.ndarray:
    """(N, 2) positions from a TUM file; none when the file is missing (a real-robot run has no truth)."""
    if not path.is_file():
        return np.zeros((0, 2))
    return read_tum(path)[1][:, :2]


def render(slam_map: GridMap, truth: GridMap | None, slam_xy: np.ndarray, truth_xy: np.ndarray, title: str) -> Image.Image:
    """Canvas in the frame of ``truth`` (or the SLAM map): walls, SLAM map, both trajectories."""
    base = truth if truth is not None else slam_map
    res, (ox, oy) = base.resolution, base.origin[:2]
    h, w = base.shape
    img = np.full((h, w, 3), 235, dtype=np.uint8)  # unknown
    # SLAM map resampled into the base grid (nearest cell)
    rows, cols = np.mgrid[0:h, 0:w]
    xy = np.stack([ox + (cols.ravel() + 0.5) * res, oy + (rows.ravel() + 0.5) * res], axis=1)
    rc = slam_map.world_to_cell(xy)
    sh, sw = slam_map.shape
    inside = (rc[:, 0] >= 0) & (rc[:, 0] < sh) & (rc[:, 1] >= 0) & (rc[:, 1] < sw)
    vals = np.full(len(xy), -1)
    vals[inside] = slam_map.data[rc[inside, 0], rc[inside, 1]]
    vals = vals.reshape(h, w)
    img[(vals >= 0) & (vals <= 25)] = (255, 255, 255)
    if truth is not None:
        img[truth.occupied()] = (170, 170, 170)
    img[vals >= 65] = (0, 0, 0)
    pic = Image.fromarray(img[::-1]).resize((w * SCALE, h * SCALE), Image.NEAREST)
    draw = ImageDraw.Draw(pic)

    def to_px(p: np.ndarray) -> list[tuple[float, float]]:
        return [((x - ox) / res * SCALE, (h - (y - oy) / res) * SCALE) for x, y in p]

    for xy_path, colour, width in ((truth_xy, (60, 190, 80), 9), (slam_xy, (30, 90, 220), 3)):  # truth wide, under
        if len(xy_path) > 1:
            draw.line(to_px(xy_path), fill=colour, width=width)
    if len(truth_xy):
        (sx, sy), r = to_px(truth_xy[:1])[0], 3 * SCALE
        draw.ellipse([sx - r, sy - r, sx + r, sy + r], outline=(200, 40, 40), width=3)
    draw.rectangle([0, 0, pic.width, 18], fill=(255, 255, 255))
    draw.text((6, 3), title, fill=(0, 0, 0))
    return pic


def plot_run(run_dir: Path, out: Path, world: str | None = None) -> Path:
    """Write the PNG of a finished run folder; returns its path."""
    config = json.loads((run_dir / "config.json").read_text()) if (run_dir / "config.json").exists() else {}
    metrics = json.loads((run_dir / "metrics.json").read_text()) if (run_dir / "metrics.json").exists() else {}
    truth = None
    world_yaml = world or config.get("world_yaml")
    if world_yaml:
        from spider_sim.worlds.world import load_world

        truth = load_world(world_yaml).grid
    slam_map = read_map(run_dir / "map.yaml")
    title = (f"{config.get('world', '?')} world, {metrics.get('sim_s', 0):.0f} s: SLAM (blue) vs truth (green); "
             f"ATE {metrics.get('ate_rmse_m') or float('nan'):.3f} m, map precision {metrics.get('map_precision') or float('nan'):.2f}")
    pic = render(slam_map, truth, read_tum_xy(run_dir / "trajectory.tum"), read_tum_xy(run_dir / "ground_truth.tum"), title)
    out.parent.mkdir(parents=True, exist_ok=True)
    pic.save(out)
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
