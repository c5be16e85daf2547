"""Generate the built-in floor plans (models/worlds/*.yaml + .pgm + .png) from code, reproducibly.

Usage: ``python scripts/make_worlds.py [OUT_DIR]`` (default: models/worlds/).
Each plan is drawn in metres on a 0.05 m raster; the building starts at (0, 0) and a 0.5 m
margin of unknown surrounds it. Free space the robot cannot reach from its spawn (outside the
outer walls, inside closed blocks) is written as unknown, so the raster is also the ground truth
a SLAM map is scored against.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import yaml
from scipy import ndimage

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from slam.map_io import GridMap, write_map  # noqa: E402

RES_M = 0.05
MARGIN_M = 0.5
WALL_M = 0.15


class Plan:
    """A W x H m floor plan raster: True = wall."""

    def __init__(self, width_m: float, height_m: float) -> None:
        self.width_m, self.height_m = width_m, height_m
        cols, rows = round((width_m + 2 * MARGIN_M) / RES_M), round((height_m + 2 * MARGIN_M) / RES_M)
        self.wall = np.zeros((rows, cols), dtype=bool)  # row 0 = lowest y

    def _cells(self, x0: float, y0: float, x1: float, y1: float) -> tuple[slice, slice]:
        def cell(v: float) -> int:  # half a cell rounds up, always (round() would round half to even)
            return math.floor((v + MARGIN_M) / RES_M + 0.5 + 1e-6)

        return slice(cell(min(y0, y1)), cell(max(y0, y1))), slice(cell(min(x0, x1)), cell(max(x0, x1)))

    def box(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """Fill the rectangle [x0, x1] x [y0, y1] [m] with wall."""
        self.wall[self._cells(x0, y0, x1, y1)] = True

    def clear(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """Cut an opening (a doorway) [m]."""
        self.wall[self._cells(x0, y0, x1, y1)] = False

    def disc(self, cx: float, cy: float, r: float) -> None:
        """A round pillar of radius r [m]."""
        rows, cols = np.indices(self.wall.shape)
        x, y = (cols + 0.5) * RES_M - MARGIN_M, (rows + 0.5) * RES_M - MARGIN_M
        self.wall |= (x - cx) ** 2 + (y - cy) ** 2 <= r * r

    def hwall(self, y: float, x0: float, x1: float) -> None:
        """A horizontal wall of thickness WALL_M centred on y."""
        self.box(x0, y - WALL_M / 2, x1, y + WALL_M / 2)

    def vwall(self, x: float, y0: float, y1: float) -> None:
        """A vertical wall of thickness WALL_M centred on x."""
        self.box(x - WALL_M / 2, y0, x + WALL_M / 2, y1)

    def alcove(self, x0: float, x1: float, north: bool, depth_m: float = 0.3) -> None:
        """A niche [x0, x1] [m] pushed out of the north or south outer wall into the margin."""
        t = WALL_M
        y_in, sign = (self.height_m - t, 1.0) if north else (t, -1.0)
        y_out = y_in + sign * (t + depth_m)
        self.clear(x0, y_in, x1, y_in + sign * t)
        self.box(x0 - t, y_out - sign * t, x1 + t, y_out)  # back wall
        self.box(x0 - t, y_in, x0, y_out), self.box(x1, y_in, x1 + t, y_out)  # side walls

    def outer(self) -> None:
        """Walls around the whole building, inside [0, W] x [0, H]."""
        w, h, t = self.width_m, self.height_m, WALL_M
        self.box(0, 0, w, t), self.box(0, h - t, w, h), self.box(0, 0, t, h), self.box(w - t, 0, w, h)

    def grid(self, spawn: tuple[float, float, float]) -> GridMap:
        """Occupancy grid: wall 100, reachable free 0, everything else unknown (-1)."""
        labels, _ = ndimage.label(~self.wall)
        r, c = int((spawn[1] + MARGIN_M) / RES_M), int((spawn[0] + MARGIN_M) / RES_M)
        if self.wall[r, c]:
            raise ValueError(f"spawn {spawn} is inside a wall")
        data = np.full(self.wall.shape, -1, dtype=np.int8)
        data[labels == labels[r, c]] = 0
        data[self.wall] = 100
        return GridMap(data=data, resolution=RES_M, origin=(-MARGIN_M, -MARGIN_M, 0.0))


def room() -> tuple[Plan, tuple[float, float, float]]:
    """A 10 x 8 m room with furniture-like obstacles and a pillar."""
    p = Plan(10.0, 8.0)
    p.outer()
    p.box(2.5, 5.0, 3.7, 5.8)  # table
    p.box(4.0, 0.15, 6.0, 0.95)  # sofa against the south wall
    p.box(7.6, 5.6, 8.4, 6.4)  # cabinet
    p.box(7.0, 1.5, 7.3, 3.5), p.box(7.0, 3.2, 8.5, 3.5)  # L-shaped shelf
    p.box(0.15, 6.6, 1.2, 7.85)  # wardrobe in the NW corner
    p.disc(5.5, 4.0, 0.25)  # pillar
    p.disc(3.0, 2.5, 0.15)  # plant pot
    return p, (1.5, 2.0, 0.0)


def office() -> tuple[Plan, tuple[float, float, float]]:
    """A 16 x 10 m office: an east-west corridor, four rooms north, three south, 0.9 m doorways."""
    p = Plan(16.0, 10.0)
    p.outer()
    south_y, north_y = 4.25, 5.75  # corridor walls
    p.hwall(south_y, 0, 16), p.hwall(north_y, 0, 16)
    for x in (4.0, 8.0, 12.0):
        p.vwall(x, north_y, 10.0 - WALL_M)
    for x in (5.5, 10.5):
        p.vwall(x, WALL_M, south_y)
    for x in (1.2, 5.6, 8.8, 13.4):  # north doorways
        p.clear(x, north_y - 0.2, x + 0.9, north_y + 0.2)
    for x in (2.0, 7.0, 13.0):  # south doorways
        p.clear(x, south_y - 0.2, x + 0.9, south_y + 0.2)
    p.clear(4.0 - 0.2, 8.2, 4.0 + 0.2, 9.1)  # a door between the two western north rooms
    for x0, y0, x1, y1 in ((1.0, 8.3, 2.6, 9.1), (5.0, 8.6, 7.0, 9.4), (9.0, 7.0, 9.8, 8.6), (13.0, 8.3, 14.6, 9.1),
                           (1.0, 1.0, 2.6, 1.8), (7.0, 1.0, 8.6, 1.8), (12.0, 2.0, 13.0, 3.0), (14.8, 0.15, 15.85, 1.2)):
        p.box(x0, y0, x1, y1)  # desks and cabinets
    p.box(10.0, 5.35, 10.6, 5.75)  # a printer against the corridor wall
    return p, (1.0, 5.0, 0.0)


def loop() -> tuple[Plan, tuple[float, float, float]]:
    """A 14 x 10 m corridor loop, 1.6 m wide, with alcoves and pillars so it is not featureless."""
    p = Plan(14.0, 10.0)
    p.outer()
    w = 1.6 + WALL_M
    p.hwall(w, w, 14.0 - w), p.hwall(10.0 - w, w, 14.0 - w)  # inner block, hollow
    p.vwall(w, w, 10.0 - w), p.vwall(14.0 - w, w, 10.0 - w)
    p.alcove(3.0, 4.2, north=True), p.alcove(8.5, 9.3, north=True), p.alcove(5.0, 6.5, north=False)
    for cx, cy in ((0.45, 3.0), (13.55, 7.0), (10.0, 0.45)):
        p.disc(cx, cy, 0.2)  # pillars
    p.box(w + 2.0, w - 0.45, w + 2.6, w), p.box(14.0 - w, 4.0, 14.0 - w + 0.45, 5.5)  # boxes against the inner walls
    p.box(0.15, 7.5, 0.55, 8.7)  # a cabinet on the west wall
    return p, (0.95, 5.0, math.pi / 2)


WORLDS = {"room": room, "office": office, "loop": loop}


def main(out_dir: Path) -> None:
    """Write every world as OUT_DIR/<name>.yaml + .pgm + .png."""
    for name, make in WORLDS.items():
        plan, spawn = make()
        yaml_path = write_map(out_dir / f"{name}.yaml", plan.grid(spawn))
        meta = yaml.safe_load(yaml_path.read_text())
        meta["spawn"] = [round(v, 6) for v in spawn]
        header = f"# Built-in world '{name}': generated by scripts/make_worlds.py; spawn = [x m, y m, yaw rad].\n"
        yaml_path.write_text(header + yaml.safe_dump(meta, sort_keys=False, default_flow_style=None))
        print(f"{yaml_path}: {plan.wall.shape[1]} x {plan.wall.shape[0]} px", file=sys.stderr)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "models" / "worlds")
