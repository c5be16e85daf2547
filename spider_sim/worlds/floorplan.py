"""Generated office-like worlds for navigation tests and benchmarks: rooms, a corridor, doors >= 0.8 m.

``office_grid`` draws the plan on a 5 cm raster as scripts/make_worlds.py does (walls 100, free
space reachable from the spawn 0, the rest unknown), so the raster is also the ground truth.
``generated_world`` wraps it as a spider_sim.worlds.world.World (optionally with movable boxes).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy import ndimage

from slam.map_io import GridMap
from spider_sim.worlds.world import MovableBox, World

RES_M = 0.05
WALL_M = 0.15
MARGIN_M = 0.5


def _cells(v: float) -> int:
    return int(math.floor((v + MARGIN_M) / RES_M + 0.5 + 1e-6))


def office_grid(width_m: float = 16.0, height_m: float = 10.0, rooms_x: int = 4, seed: int = 0, corridor_m: float = 1.5,
                door_m: tuple[float, float] = (0.85, 1.1), furniture: int = 1) -> tuple[GridMap, tuple[float, float, float]]:
    """An office: an east-west corridor, ``rooms_x`` rooms north and south of it, a door from each room to the
    corridor (width drawn from ``door_m``, >= 0.8 m), some doors between neighbouring rooms, ``furniture``
    boxes per room kept clear of the doors. Returns (grid, spawn at the corridor's west end)."""
    if door_m[0] < 0.8:
        raise ValueError(f"doors must be >= 0.8 m wide, got {door_m}")
    rng = np.random.default_rng(seed)
    cols, rows = _cells(width_m + MARGIN_M), _cells(height_m + MARGIN_M)
    wall = np.zeros((rows, cols), dtype=bool)

    def box(x0, y0, x1, y1, v=True):
        wall[_cells(min(y0, y1)):_cells(max(y0, y1)), _cells(min(x0, x1)):_cells(max(x0, x1))] = v

    t = WALL_M
    box(0, 0, width_m, t), box(0, height_m - t, width_m, height_m), box(0, 0, t, height_m), box(width_m - t, 0, width_m, height_m)
    yc = height_m / 2
    ys, yn = yc - corridor_m / 2, yc + corridor_m / 2
    box(0, ys - t / 2, width_m, ys + t / 2), box(0, yn - t / 2, width_m, yn + t / 2)
    xs = np.linspace(0, width_m, rooms_x + 1)
    for x in xs[1:-1]:
        box(x - t / 2, yn, x + t / 2, height_m), box(x - t / 2, 0, x + t / 2, ys)
    doors = []
    for i in range(rooms_x):
        for south in (False, True):
            w = float(rng.uniform(*door_m))
            x0 = float(rng.uniform(xs[i] + 0.4, xs[i + 1] - 0.4 - w))
            y = ys if south else yn
            box(x0, y - t, x0 + w, y + t, False)
            doors.append((x0 + w / 2, y))
        w = float(rng.uniform(*door_m))
        if i < rooms_x - 1 and rng.random() < 0.5 and height_m - yn - 1.0 > w:  # a door to the next room north
            y0 = float(rng.uniform(yn + 0.5, height_m - 0.5 - w))
            box(xs[i + 1] - t, y0, xs[i + 1] + t, y0 + w, False)
            doors.append((xs[i + 1], y0 + w / 2))
    for i in range(rooms_x):
        for lo, hi in ((yn + t, height_m - t), (t, ys - t)):
            for _ in range(furniture):
                for _try in range(20):
                    bw, bh = rng.uniform(0.4, 1.2), rng.uniform(0.4, 0.8)
                    x0, y0 = rng.uniform(xs[i] + 0.3, xs[i + 1] - 0.3 - bw), rng.uniform(lo + 0.05, hi - 0.05 - bh)
                    cx, cy = x0 + bw / 2, y0 + bh / 2
                    if all(math.hypot(cx - dx, cy - dy) > 1.6 + max(bw, bh) / 2 for dx, dy in doors):
                        box(x0, y0, x0 + bw, y0 + bh)
                        break
    spawn = (1.0, yc, 0.0)
    labels, _ = ndimage.label(~wall)
    r, c = _cells(spawn[1]), _cells(spawn[0])
    data = np.full(wall.shape, -1, dtype=np.int8)
    data[labels == labels[r, c]] = 0
    data[wall] = 100
    return GridMap(data=data, resolution=RES_M, origin=(-MARGIN_M, -MARGIN_M, 0.0)), spawn


def generated_world(name: str = "gen_office", movable: tuple[MovableBox, ...] = (), spawn: tuple[float, float, float] | None = None,
                    **kw) -> World:
    """``office_grid(**kw)`` as a World for SimRobot (not on disk: yaml_path is a placeholder)."""
    grid, sp = office_grid(**kw)
    return World(name=name, yaml_path=Path(f"<generated:{name}>"), grid=grid, spawn=spawn or sp, movable=tuple(movable))


def world_with_boxes(world: World, boxes: tuple[MovableBox, ...]) -> World:
    """The same floor plan with movable boxes added (they start hidden)."""
    return World(name=world.name, yaml_path=world.yaml_path, grid=world.grid, spawn=world.spawn, movable=tuple(boxes))
