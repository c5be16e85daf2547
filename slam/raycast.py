"""Exact grid ray traversal (Amanatides & Woo 1987) for free-space updates, as a numba kernel.

Coordinates are continuous cell units (u = (x - origin_x) / resolution); cell (col, row) =
(floor(u), floor(v)). Every cell the segment passes through is visited once, in order, exactly
|d col| + |d row| + 1 cells, so the loop always ends.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def ray_cells(u0: float, v0: float, u1: float, v1: float, out_col: np.ndarray, out_row: np.ndarray) -> int:
    """Cells from (u0, v0) to (u1, v1) into out_col/out_row (start and end included); returns the count."""
    c, r = int(math.floor(u0)), int(math.floor(v0))
    ce, re = int(math.floor(u1)), int(math.floor(v1))
    du, dv = u1 - u0, v1 - v0
    step_c = 1 if du > 0 else -1
    step_r = 1 if dv > 0 else -1
    if du != 0.0:
        t_max_c = ((c + (1 if du > 0 else 0)) - u0) / du
        t_delta_c = abs(1.0 / du)
    else:
        t_max_c, t_delta_c = np.inf, np.inf
    if dv != 0.0:
        t_max_r = ((r + (1 if dv > 0 else 0)) - v0) / dv
        t_delta_r = abs(1.0 / dv)
    else:
        t_max_r, t_delta_r = np.inf, np.inf
    total = min(abs(ce - c) + abs(re - r) + 1, len(out_col))
    for n in range(total):
        out_col[n], out_row[n] = c, r
        if t_max_c < t_max_r:
            if c == ce:  # float round-off: never step past the end column
                r += step_r
                t_max_r += t_delta_r
            else:
                c += step_c
                t_max_c += t_delta_c
        else:
            if r == re:
                c += step_c
                t_max_c += t_delta_c
            else:
                r += step_r
                t_max_r += t_delta_r
    return total
