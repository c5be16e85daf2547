"""Frontier search (explore_lite's frontier_search, pure): occupancy grid in, frontiers out.

A frontier cell is an unknown cell with a free 4-neighbour; frontiers are 8-connected groups of
such cells (scipy.ndimage.label). Each frontier carries what both selection rules need: size,
centroid, the cell nearest the robot (explore_lite's ``min_distance``) and its information gain
(unknown area within the sensor's reach of the frontier). The cost formulas sit in one function
each: ``explore_lite_cost`` (the baseline) and ``gain_score`` (ours; see nav/explorer.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage

from nav.visibility import visible_window


@dataclass
class Frontier:
    cells: np.ndarray  # (K, 2) (row, col) of the frontier's unknown cells
    size_m: float  # K * resolution: explore_lite's size in metres
    centroid: np.ndarray  # (2,) world [m]
    nearest: np.ndarray  # (2,) world [m] of the frontier cell nearest the robot
    min_distance_m: float  # Euclidean robot -> nearest cell [m]
    gain_m2: float = 0.0  # unknown area within gain_radius of the centroid [m^2]
    goal: np.ndarray | None = None  # (2,) reachable free cell to drive to [m], filled by the explorer
    travel_m: float = np.inf  # path cost from the robot to ``goal`` [m], filled by the explorer
    cells_xy: np.ndarray | None = None  # (K, 2) world [m] of ``cells`` (their centres)
    visible_m2: float = 0.0  # unknown area the lidar would see from ``goal`` (ray cast, walls block) [m^2], filled by the explorer


def unseen_mask(data: np.ndarray, free_thresh: int = 50, known_free_thresh: int | None = None) -> np.ndarray:
    """Cells not yet known (H, W) bool: unknown, and with ``known_free_thresh`` < ``free_thresh`` also the
    cells only seen once or twice (known_free_thresh <= value < free_thresh: free enough to drive on,
    not yet free enough to be on the map as free, e.g. map.pgm's 25 %)."""
    unknown = data < 0
    if known_free_thresh is not None and known_free_thresh < free_thresh:
        unknown |= (data >= known_free_thresh) & (data < free_thresh)
    return unknown


def fill_beam_gaps(data: np.ndarray, cells: int = 2) -> np.ndarray:
    """``data`` with unknown gaps of up to ~2 * ``cells`` cells inside seen space given the nearest seen cell's value.

    Far from the lidar its beams are further apart than a cell: the map there has unknown slivers
    between seen cells. They are no frontier (nothing unknown lies behind them), but a long sliver
    reaches right up to the robot and would be its nearest goal, reached at once and seen no better.
    A morphological closing of the seen cells finds them (scipy.ndimage)."""
    if cells <= 0:
        return data
    seen = data >= 0
    closed = ndimage.binary_closing(seen, structure=np.ones((3, 3), dtype=bool), iterations=cells, border_value=0)
    gaps = closed & ~seen
    if not gaps.any():
        return data
    _, (ir, ic) = ndimage.distance_transform_edt(~seen, return_indices=True)
    out = data.copy()
    out[gaps] = data[ir[gaps], ic[gaps]]
    return out


def frontier_mask(data: np.ndarray, free_thresh: int = 50, known_free_thresh: int | None = None) -> np.ndarray:
    """Unknown cells (H, W) bool with at least one free 4-neighbour; with ``known_free_thresh``, also the
    seldom-seen cells (see ``unseen_mask``) with a well-known free 4-neighbour (value < known_free_thresh)."""
    cross = ndimage.generate_binary_structure(2, 1)
    free = (data >= 0) & (data < free_thresh)
    out = (data < 0) & ndimage.binary_dilation(free, structure=cross)
    if known_free_thresh is not None and known_free_thresh < free_thresh:
        well = (data >= 0) & (data < known_free_thresh)
        seldom = (data >= known_free_thresh) & (data < free_thresh)
        out |= seldom & ndimage.binary_dilation(well, structure=cross)
    return out


def find_frontiers(data: np.ndarray, resolution_m: float, origin_xy, robot_xy, min_size_m: float = 0.5,
                   gain_radius_m: float = 2.0, free_thresh: int = 50, known_free_thresh: int | None = None,
                   exclude: np.ndarray | None = None) -> list[Frontier]:
    """Frontiers of an occupancy grid (int8, -1 unknown, row 0 = lowest y) at least ``min_size_m`` long
    (``exclude``: (H, W) bool cells that are no frontier, e.g. where the robot has stood)."""
    mask = frontier_mask(data, free_thresh, known_free_thresh)
    if exclude is not None:
        mask &= ~exclude
    labels, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return []
    origin = np.asarray(origin_xy, dtype=float)[:2]
    robot = np.asarray(robot_xy, dtype=float)[:2]
    unknown = unseen_mask(data, free_thresh, known_free_thresh).astype(np.float32)
    k = max(int(round(gain_radius_m / resolution_m)), 1)
    gain_map = ndimage.uniform_filter(unknown, size=2 * k + 1, mode="constant") * (2 * k + 1) ** 2 * resolution_m ** 2
    rows, cols = np.nonzero(labels)
    lab = labels[rows, cols]
    order = np.argsort(lab, kind="stable")
    rows, cols, lab = rows[order], cols[order], lab[order]
    starts = np.searchsorted(lab, np.arange(1, n + 1))
    ends = np.append(starts[1:], len(lab))
    out: list[Frontier] = []
    for s, e in zip(starts, ends):
        size_m = (e - s) * resolution_m
        if size_m < min_size_m:
            continue
        rc = np.stack([rows[s:e], cols[s:e]], axis=1)
        xy = origin + (rc[:, ::-1] + 0.5) * resolution_m
        d = np.hypot(xy[:, 0] - robot[0], xy[:, 1] - robot[1])
        i = int(np.argmin(d))
        centroid = xy.mean(axis=0)
        cr, cc = np.clip(((centroid - origin) / resolution_m).astype(int)[::-1], 0, np.array(data.shape) - 1)
        out.append(Frontier(cells=rc, size_m=float(size_m), centroid=centroid, nearest=xy[i], min_distance_m=float(d[i]),
                            gain_m2=float(gain_map[cr, cc]), cells_xy=xy))
    return out


def explore_lite_frontiers(data: np.ndarray, resolution_m: float, origin_xy, robot_xy, min_size_m: float = 0.5,
                           free_thresh: int = 50, exclude: np.ndarray | None = None) -> list[Frontier]:
    """explore_lite's frontier search (frontier_search.cpp ``searchFrom``): only frontiers that touch the free
    space connected (4-neighbours, through free cells) to the free cell nearest the robot; the rest as
    ``find_frontiers`` (unknown cells with a free 4-neighbour, 8-connected groups, size = cells * resolution)."""
    cross = ndimage.generate_binary_structure(2, 1)
    free = (data >= 0) & (data < free_thresh)
    if not free.any():
        return []
    origin = np.asarray(origin_xy, dtype=float)[:2]
    rc = np.floor((np.asarray(robot_xy, dtype=float)[:2] - origin) / resolution_m).astype(int)[::-1]
    labels, _ = ndimage.label(free, structure=cross)
    h, w = data.shape
    r, c = int(np.clip(rc[0], 0, h - 1)), int(np.clip(rc[1], 0, w - 1))
    if labels[r, c] == 0:  # nearestCell(FREE_SPACE): the free cell nearest the robot
        _, (ir, ic) = ndimage.distance_transform_edt(labels == 0, return_indices=True)
        r, c = int(ir[r, c]), int(ic[r, c])
    reach = labels == labels[r, c]
    mask = (data < 0) & ndimage.binary_dilation(reach, structure=cross)
    if exclude is not None:
        mask &= ~exclude
    keep = data.copy()
    keep[(data < 0) & ~mask] = 100  # unknown cells off the robot's free space are no frontier material here
    keep[free & ~reach] = 100
    return find_frontiers(keep, resolution_m, origin, robot_xy, min_size_m, 0.0, free_thresh)


def explore_lite_cost(f: Frontier, potential_scale: float = 3.0, gain_scale: float = 1.0, resolution_m: float | None = None) -> float:
    """explore_lite's frontier cost (lower is better): potential_scale * min_distance - gain_scale * size.

    With ``resolution_m``, as m-explore's frontier_search.cpp computes it: ``potential_scale *
    min_distance * resolution - gain_scale * size * resolution`` with min_distance in metres and size in
    cells, i.e. the distance term scaled down by the resolution (0.05 at 5 cm: size dominates)."""
    if resolution_m is None:
        return potential_scale * f.min_distance_m - gain_scale * f.size_m
    return potential_scale * f.min_distance_m * resolution_m - gain_scale * f.size_m


@numba.njit(cache=True, nogil=True)
def _cast_unknown(unknown, wall, r0, c0, range_cells, n_rays):
    """Unknown cells (count) hit by ``n_rays`` rays from (r0, c0) before a wall or ``range_cells``; each cell once."""
    win = visible_window(wall, r0, c0, range_cells, n_rays)
    h, w = unknown.shape
    count = 0
    for i in range(win.shape[0]):
        r = r0 - range_cells + i
        if 0 <= r < h:
            for j in range(win.shape[1]):
                c = c0 - range_cells + j
                if win[i, j] and 0 <= c < w and unknown[r, c]:
                    count += 1
    return count


def visible_unknown_m2(unknown: np.ndarray, wall: np.ndarray, rc, resolution_m: float, range_m: float, n_rays: int = 720) -> float:
    """Unknown area [m^2] a 360-degree lidar at cell ``rc`` would see within ``range_m``: rays through free and
    unknown cells, stopped by walls (unknown space is seen through, as it is likely open beyond a frontier)."""
    k = max(int(round(range_m / resolution_m)), 1)
    return _cast_unknown(unknown, wall, int(rc[0]), int(rc[1]), k, int(n_rays)) * resolution_m ** 2


def gain_score(f: Frontier, travel_offset_m: float = 1.0) -> float:
    """Our rule (higher is better): information gain per metre of real path, gain_m2 / (travel_m + offset)."""
    return f.gain_m2 / (f.travel_m + travel_offset_m)
