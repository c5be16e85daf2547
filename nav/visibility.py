"""What a 360-degree lidar at a grid cell sees: one ray-marching kernel for the exploration gain and the score.

Rays leave the cell centre every 360/n_rays degrees and step one cell at a time until a wall or the range;
every cell they cross is visible. ``nav.frontiers`` counts the unknown cells in that set (the information
gain of a goal) and ``nav.coverage`` unites the sets of many poses (what the world lets a robot map), so
both stand on the same notion of "seen".
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def visible_window(wall: np.ndarray, r0: int, c0: int, range_cells: int, n_rays: int) -> np.ndarray:
    """(2R+1, 2R+1) bool, R = ``range_cells``: cell (r0 - R + i, c0 - R + j) is crossed by a ray from (r0, c0)
    before a ``wall`` cell, the grid's edge or the range. The start cell itself is not marked."""
    h, w = wall.shape
    seen = np.zeros((2 * range_cells + 1, 2 * range_cells + 1), dtype=np.bool_)
    for k in range(n_rays):
        a = 2.0 * math.pi * k / n_rays
        dr, dc = math.sin(a), math.cos(a)
        for s in range(1, range_cells + 1):
            r = int(math.floor(r0 + 0.5 + dr * s))
            c = int(math.floor(c0 + 0.5 + dc * s))
            if r < 0 or r >= h or c < 0 or c >= w or wall[r, c]:
                break
            seen[r - r0 + range_cells, c - c0 + range_cells] = True
    return seen
