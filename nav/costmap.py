"""Costmap from the SLAM occupancy grid, as Nav2's costmap_2d: static layer, obstacle layer, inflation.

Costs are Nav2's uint8 scale: 0 free, 1..252 inflated (falling off with distance), 253 inscribed
(the robot's centre here means its footprint touches an obstacle), 254 lethal, 255 unknown.
Inflation (Nav2's InflationLayer formula): for a cell at distance d [m] from the nearest lethal
cell, cost = 253 if d <= robot_radius, else 252 * exp(-cost_scaling_factor * (d - robot_radius))
while d <= inflation_radius, else 0. Distances come from scipy.ndimage's exact Euclidean distance
transform, which does in C what a hand-written brushfire would do in Python.

Unknown space is a choice of the planner (``allow_unknown``): the costmap keeps it as 255 and says
so; ``dist_m`` is measured for unknown cells too, so the planner can keep a path through unknown
space off the known walls. Updates are incremental: a new map of the same (or a grown, cell-aligned) frame re-inflates
only the window around the cells whose lethal/unknown state changed; a new frame that does not
align is rebuilt whole.

Grids follow nav_msgs/OccupancyGrid (slam.map_io.GridMap): row 0 = lowest y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

FREE, INSCRIBED, LETHAL, UNKNOWN = 0, 253, 254, 255
MAX_INFLATED = 252


@dataclass(frozen=True)
class CostmapConfig:
    """Parameters with Nav2's names where they mean the same."""

    robot_radius_m: float = 0.29  # footprint radius: from the robot description (spider.navigation.navigator)
    inflation_radius_m: float = 0.65  # cost is 0 beyond this distance from a lethal cell [m]
    cost_scaling_factor: float = 8.0  # [1/m] how fast the inflated cost falls off
    occupied_thresh: int = 65  # occupancy percent at or above which a map cell is lethal
    free_thresh: int = 50  # occupancy percent below which a map cell is free (between: unknown): a live SLAM
    # map says 40 after one miss (slam occupancy_map, p_free 0.4), so 50 = "more likely free than not"

    def __post_init__(self) -> None:
        if not (self.robot_radius_m > 0 and self.inflation_radius_m >= self.robot_radius_m):
            raise ValueError(f"need 0 < robot_radius_m <= inflation_radius_m, got {self.robot_radius_m}, {self.inflation_radius_m}")


def classify(data: np.ndarray, cfg: CostmapConfig) -> tuple[np.ndarray, np.ndarray]:
    """(lethal, unknown) boolean masks of an occupancy grid (int8, -1 unknown, 0..100)."""
    d = np.asarray(data)
    lethal = d >= cfg.occupied_thresh
    unknown = (d < 0) | ((d >= cfg.free_thresh) & ~lethal)
    return lethal, unknown


def inflate(lethal: np.ndarray, unknown: np.ndarray, resolution_m: float, cfg: CostmapConfig) -> tuple[np.ndarray, np.ndarray]:
    """Costs (H, W) uint8 and distance to the nearest lethal cell (H, W) float32 [m] (capped)."""
    cap = cfg.inflation_radius_m + 2 * resolution_m
    if lethal.any():
        dist = ndimage.distance_transform_edt(~lethal) * resolution_m
    else:
        dist = np.full(lethal.shape, cap)
    dist = np.minimum(dist, cap).astype(np.float32)
    return cost_from_distance(dist, cfg, resolution_m, lethal, unknown), dist


def cost_from_distance(dist: np.ndarray, cfg: CostmapConfig, resolution_m: float, lethal: np.ndarray, unknown: np.ndarray) -> np.ndarray:
    """Nav2's inflation formula on cell-centre distances; the wall's surface is half a cell nearer."""
    d = dist - 0.5 * resolution_m  # centre of the lethal cell -> its edge
    cost = np.where(d <= cfg.robot_radius_m, INSCRIBED,
                    np.where(d <= cfg.inflation_radius_m, MAX_INFLATED * np.exp(-cfg.cost_scaling_factor * (d - cfg.robot_radius_m)), 0))
    cost = cost.astype(np.uint8)
    cost[unknown] = UNKNOWN
    cost[lethal] = LETHAL
    return cost


class Costmap:
    """The static layer (the SLAM or a saved map) + an obstacle layer (recent scans), inflated.

    ``cost`` (H, W) uint8 and ``dist_m`` (H, W) float32 are what the planner and controller read;
    the arrays are replaced, never mutated in place, so a reader holding one keeps a consistent view.
    """

    def __init__(self, cfg: CostmapConfig | None = None) -> None:
        self.cfg = cfg or CostmapConfig()
        self.resolution = 0.0
        self.origin = np.zeros(2)  # (x, y) of the lower-left corner of cell (0, 0) [m]
        self.static_lethal = np.zeros((0, 0), bool)
        self.unknown = np.zeros((0, 0), bool)
        self.obstacle = np.zeros((0, 0), bool)  # obstacle layer: marked by scans (nav.obstacles)
        self.cost = np.zeros((0, 0), np.uint8)
        self.dist_m = np.zeros((0, 0), np.float32)
        self.updates = {"full": 0, "incremental": 0, "unchanged": 0, "cells": 0}
        self.version = 0  # bumped whenever ``cost`` changes (planners cache what they derive from it)
        self._mult_cache = None  # nav.planner's step multipliers of this version
        self._coarse_cache = None  # nav.planner's max-pooled copy of this version
        self._unknown_cache = None  # nav.planner's costs of unknown cells of this version
        self.dist_resolution = 0.0  # cell size ``dist_m`` was measured on, when not ``resolution`` (a pooled copy)

    # ---- geometry ---------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.cost.shape  # type: ignore[return-value]

    @property
    def lethal(self) -> np.ndarray:
        return self.static_lethal | self.obstacle

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """World (..., 2) [m] -> integer (..., 2) (row, col); may fall outside."""
        xy = np.asarray(xy, dtype=float)
        rc = np.floor((xy[..., ::-1] - self.origin[::-1]) / self.resolution)
        return rc.astype(np.int64)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """(..., 2) (row, col) -> world (..., 2) (x, y) of the cell centres [m]."""
        rc = np.asarray(rc, dtype=float)
        return self.origin + (rc[..., ::-1] + 0.5) * self.resolution

    def inside(self, rc: np.ndarray) -> np.ndarray:
        rc = np.asarray(rc)
        h, w = self.shape
        return (rc[..., 0] >= 0) & (rc[..., 0] < h) & (rc[..., 1] >= 0) & (rc[..., 1] < w)

    def cost_at(self, xy: np.ndarray) -> np.ndarray:
        """Cost at world points (..., 2); outside the map: UNKNOWN."""
        rc = self.world_to_cell(xy)
        ok = self.inside(rc)
        out = np.full(rc.shape[:-1], UNKNOWN, dtype=np.uint8)
        out[ok] = self.cost[rc[ok][:, 0], rc[ok][:, 1]]
        return out

    def clearance_at(self, xy: np.ndarray) -> np.ndarray:
        """Distance [m] from world points (..., 2) to the nearest lethal cell's edge (capped); outside: 0."""
        rc = self.world_to_cell(xy)
        ok = self.inside(rc)
        out = np.zeros(rc.shape[:-1], dtype=float)
        out[ok] = self.dist_m[rc[ok][:, 0], rc[ok][:, 1]] - 0.5 * self.resolution
        return out

    # ---- updates ----------------------------------------------------------------------------
    def update_map(self, data: np.ndarray, resolution_m: float, origin_xy) -> str:
        """Take a new static map (int8 occupancy, row 0 = lowest y); returns 'full', 'incremental' or 'unchanged'."""
        lethal, unknown = classify(data, self.cfg)
        origin = np.asarray(origin_xy, dtype=float)[:2]
        shift = self._aligned_shift(resolution_m, origin, lethal.shape)
        if shift is None:
            self.resolution, self.origin = float(resolution_m), origin
            self.static_lethal, self.unknown = lethal, unknown
            self.obstacle = np.zeros_like(lethal)
            self._rebuild()
            return "full"
        # re-embed the previous layers in the new (grown) frame, then diff
        dr, dc = shift
        old_lethal = self._embed(self.static_lethal, lethal.shape, dr, dc, False)
        old_unknown = self._embed(self.unknown, lethal.shape, dr, dc, True)
        self.obstacle = self._embed(self.obstacle, lethal.shape, dr, dc, False)
        self.cost = self._embed(self.cost, lethal.shape, dr, dc, UNKNOWN)
        self.version += 1
        self.dist_m = self._embed(self.dist_m, lethal.shape, dr, dc, np.float32(self.cfg.inflation_radius_m + 2 * resolution_m))
        self.origin = origin
        changed = (old_lethal != lethal) | (old_unknown != unknown)
        self.static_lethal, self.unknown = lethal, unknown
        if not changed.any():
            self.updates["unchanged"] += 1
            return "unchanged"
        self._reinflate(changed)
        return "incremental"

    def set_obstacles(self, mask: np.ndarray) -> None:
        """Replace the obstacle layer (H, W) bool (cells marked lethal by recent scans) and re-inflate where it changed."""
        if mask.shape != self.shape:
            raise ValueError(f"obstacle layer shape {mask.shape} != costmap {self.shape}")
        changed = mask != self.obstacle
        self.obstacle = mask.copy()
        if changed.any():
            self._reinflate(changed)

    def _aligned_shift(self, res: float, origin: np.ndarray, shape: tuple[int, int]) -> tuple[int, int] | None:
        """Offset (rows, cols) of the old grid inside the new one when the frames align and the new one covers it."""
        if self.cost.size == 0 or abs(res - self.resolution) > 1e-9:
            return None
        off = (self.origin - origin) / res  # old origin in new cells (x, y)
        if np.any(np.abs(off - np.round(off)) > 1e-3):
            return None
        dc, dr = int(round(off[0])), int(round(off[1]))
        h, w = self.shape
        if dr < 0 or dc < 0 or dr + h > shape[0] or dc + w > shape[1]:
            return None
        return dr, dc

    @staticmethod
    def _embed(a: np.ndarray, shape: tuple[int, int], dr: int, dc: int, fill) -> np.ndarray:
        if a.shape == shape and dr == 0 and dc == 0:
            return a.copy()
        out = np.full(shape, fill, dtype=a.dtype)
        out[dr:dr + a.shape[0], dc:dc + a.shape[1]] = a
        return out

    def _rebuild(self) -> None:
        self.cost, self.dist_m = inflate(self.lethal, self.unknown, self.resolution, self.cfg)
        self.version += 1
        self.updates["full"] += 1
        self.updates["cells"] += self.cost.size

    def _reinflate(self, changed: np.ndarray) -> None:
        """Recompute costs in the bounding box of the changed cells grown by the inflation radius.

        A cell's distance can only be affected by lethal cells within the cap distance, so the EDT
        runs on the box grown by twice the cap and only the inner box (grown once) is written back.
        """
        rows, cols = np.nonzero(changed)
        h, w = self.shape
        cap = int(np.ceil((self.cfg.inflation_radius_m + 2 * self.resolution) / self.resolution)) + 1
        r0, r1 = max(rows.min() - cap, 0), min(rows.max() + cap + 1, h)
        c0, c1 = max(cols.min() - cap, 0), min(cols.max() + cap + 1, w)
        R0, R1, C0, C1 = max(r0 - cap, 0), min(r1 + cap, h), max(c0 - cap, 0), min(c1 + cap, w)
        if (R1 - R0) * (C1 - C0) > 0.6 * h * w:
            self._rebuild()
            return
        lethal = self.lethal[R0:R1, C0:C1]
        cost, dist = inflate(lethal, self.unknown[R0:R1, C0:C1], self.resolution, self.cfg)
        new_cost, new_dist = self.cost.copy(), self.dist_m.copy()
        new_cost[r0:r1, c0:c1] = cost[r0 - R0:r1 - R0, c0 - C0:c1 - C0]
        new_dist[r0:r1, c0:c1] = dist[r0 - R0:r1 - R0, c0 - C0:c1 - C0]
        self.cost, self.dist_m = new_cost, new_dist
        self.version += 1
        self.updates["incremental"] += 1
        self.updates["cells"] += (r1 - r0) * (c1 - c0)
