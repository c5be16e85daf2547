"""How much of a world a map has covered: the exploration score (pure: grids in, a share out).

The score is the share of the world's *reachable free area* that the map knows. Reachable means what an
exploring robot can possibly map: free cells that its lidar sees from some place its body fits, connected
to where it starts (``observable_free``). A gap beside a table too narrow for the body, seen from
nowhere, is not the explorer's to map. A true free cell counts as mapped when the map knows it as free,
or (``wall_tolerance_cells``) knows it as occupied right beside a true wall: a wall drawn one cell thicker
is the map's discretisation (a lidar endpoint lands on either side of a cell edge), not unexplored area.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy import ndimage

from nav.visibility import visible_window


def sample_grid(data: np.ndarray, resolution_m: float, origin_xy, xy: np.ndarray, outside: int = -1) -> np.ndarray:
    """Values of an occupancy grid (row 0 = lowest y) at world points (K, 2); ``outside`` beyond its edge."""
    col = np.floor((xy[:, 0] - origin_xy[0]) / resolution_m).astype(np.int64)
    row = np.floor((xy[:, 1] - origin_xy[1]) / resolution_m).astype(np.int64)
    h, w = data.shape
    ok = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    out = np.full(len(xy), outside, dtype=np.int16)
    out[ok] = data[row[ok], col[ok]]
    return out


def mapped_free_cells(truth_data: np.ndarray, truth_res: float, truth_origin, map_data: np.ndarray, map_res: float, map_origin,
                      free_thresh: int = 25, region: np.ndarray | None = None, wall_tolerance_cells: int = 0,
                      occupied_thresh: int = 65) -> tuple[np.ndarray, np.ndarray]:
    """World centres (K, 2) of the world's free cells (truth == 0, within ``region`` when given: see
    ``observable_free``) and (K,) bool: does the map know it as free (0 <= value < free_thresh) at the
    same place; with ``wall_tolerance_cells`` a cell within that many truth cells of a true wall also
    counts when the map knows it as occupied (a wall drawn one cell thicker)."""
    free = truth_data == 0
    if region is not None:
        free = free & region
    rows, cols = np.nonzero(free)
    xy = np.stack([truth_origin[0] + (cols + 0.5) * truth_res, truth_origin[1] + (rows + 0.5) * truth_res], axis=1)
    v = sample_grid(map_data, map_res, map_origin, xy)
    known = (v >= 0) & (v < free_thresh)
    if wall_tolerance_cells > 0 and rows.size:
        near = ndimage.distance_transform_edt(truth_data < occupied_thresh)  # [truth cells] to a true wall cell
        beside = near[rows, cols] <= wall_tolerance_cells + 1e-9
        known |= beside & (v >= occupied_thresh)
    return xy, known


def mapped_free_share(*args, **kw) -> float:
    """Share of the cells of ``mapped_free_cells`` (same arguments) that the map knows; nan if none."""
    _, known = mapped_free_cells(*args, **kw)
    return float(np.mean(known)) if known.size else float("nan")


@numba.njit(cache=True, nogil=True)
def _mark_visible(wall, seen, r0, c0, range_cells, n_rays):
    """Mark in ``seen`` the cells ``n_rays`` rays from (r0, c0) cross before a wall or ``range_cells``."""
    win = visible_window(wall, r0, c0, range_cells, n_rays)
    h, w = seen.shape
    for i in range(win.shape[0]):
        r = r0 - range_cells + i
        if 0 <= r < h:
            for j in range(win.shape[1]):
                c = c0 - range_cells + j
                if win[i, j] and 0 <= c < w:
                    seen[r, c] = True


def observable_free(truth_data: np.ndarray, resolution_m: float, start_rc, robot_radius_m: float, range_m: float,
                    stride_m: float = 0.25, n_rays: int = 1440) -> np.ndarray:
    """(H, W) bool: the free cells a lidar at the body centre sees from some pose the body fits in.

    Poses: free cells farther than ``robot_radius_m`` from every wall, 8-connected to ``start_rc``
    (the spawn; if the spawn itself is that close to a wall, its nearest such cell), sampled every
    ``stride_m``; from each, ``n_rays`` rays over 360 deg up to ``range_m``, stopped by walls.
    Computed once per world (about a second for a 17 x 11 m office).
    """
    free = truth_data == 0
    wall = truth_data >= 65
    dist = ndimage.distance_transform_edt(~wall) * resolution_m
    fits = free & (dist > robot_radius_m)
    lab, _ = ndimage.label(fits, structure=np.ones((3, 3), dtype=bool))
    r0, c0 = int(start_rc[0]), int(start_rc[1])
    if not fits[r0, c0]:
        rr, cc = np.nonzero(fits)
        if rr.size == 0:
            return np.zeros_like(free)
        i = int(np.argmin((rr - r0) ** 2 + (cc - c0) ** 2))
        r0, c0 = int(rr[i]), int(cc[i])
    reach = lab == lab[r0, c0]
    k = max(int(round(stride_m / resolution_m)), 1)
    rr, cc = np.nonzero(reach)
    pick = ((rr - r0) % k == 0) & ((cc - c0) % k == 0)
    seen = np.zeros_like(free)
    seen[reach] = True
    range_cells = max(int(round(range_m / resolution_m)), 1)
    for r, c in zip(rr[pick], cc[pick]):
        _mark_visible(wall, seen, int(r), int(c), range_cells, int(n_rays))
    return seen & free
