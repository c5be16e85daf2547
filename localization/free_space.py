"""Uniform pose samples over a map's free space: global localisation and random-particle injection."""

from __future__ import annotations

import numpy as np

from slam.map_io import GridMap


class FreeSpace:
    """Free cells (value 0..25) of a map; ``sample(n)`` -> poses (n, 3) uniform in them, yaw uniform."""

    def __init__(self, grid: GridMap) -> None:
        free = (grid.data >= 0) & (grid.data <= 25)
        if not free.any():
            raise ValueError("the map has no free cell to spread particles over")
        self.grid = grid
        self.rows, self.cols = np.nonzero(free)
        self.area_m2 = float(len(self.rows) * grid.resolution**2)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        k = rng.integers(0, len(self.rows), n)
        res, (ox, oy) = self.grid.resolution, self.grid.origin[:2]
        out = np.empty((n, 3))
        out[:, 0] = ox + (self.cols[k] + rng.random(n)) * res
        out[:, 1] = oy + (self.rows[k] + rng.random(n)) * res
        out[:, 2] = rng.uniform(-np.pi, np.pi, n)
        return out

    def contains(self, xy: np.ndarray) -> bool:
        """True if the point (2,) is on a free cell of the map."""
        row, col = self.grid.world_to_cell(np.asarray(xy, dtype=float)[None, :2])[0]
        h, w = self.grid.shape
        return bool(0 <= row < h and 0 <= col < w and 0 <= self.grid.data[row, col] <= 25)
