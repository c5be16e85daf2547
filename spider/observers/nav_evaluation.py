"""Sim-only measures of a navigation run (evaluation only, never fed back to the stack).

An observer of the state stream that reads the sim's truth (spider/runtime/truth.py: the
snapshot's true pose, ``SimTruth.contact_pairs`` and ``feet_xy``): collisions of the robot's body
or legs with walls and boxes (a new robot-world contact pair is one collision), the minimum clearance of the feet and the body's corners to the true walls (the
world's raster), and the share of the world's free area the SLAM map covers, against sim time,
at every new map. ``metrics()`` is what metrics.json gets; ``spider run --goal/--explore`` and
the nav harness attach it the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage

import se2
from nav.coverage import mapped_free_share, observable_free
from spider.robot.description import RobotDescription
from spider.robot.footprint import footprint_radius_m
from spider.runtime.truth import SimTruth  # the costmap's radius, without its safety margin


@dataclass
class NavTruth:
    coverage: list = field(default_factory=list)  # (t, share) at every new map
    collisions: int = 0  # contact episodes (a new robot-world contact pair)
    collision_pairs: set = field(default_factory=set)  # (robot geom, world geom) names
    min_clearance_m: float = math.inf


class NavEvaluation:
    """See the module docstring. ``truth``: the run's SimTruth; ``world``: its spider_sim.worlds.world.World."""

    def __init__(self, truth: SimTruth, world: Any, description: RobotDescription, record: NavTruth | None = None,
                 clearance_every: int = 5) -> None:
        self.truth, self.world, self.description = truth, world, description
        self.record = record if record is not None else NavTruth()
        g = world.grid
        self._wall_dist = ndimage.distance_transform_edt(~g.occupied()) * g.resolution - 0.5 * g.resolution  # [m] to a wall's edge
        desc = description
        self._body_half = np.asarray(desc.body_size_m[:2], dtype=float) / 2
        self._radius = np.concatenate([np.full(8, float(desc.foot_radius_m)), np.zeros(4)])  # feet are balls, corners points
        self._contacts: set = set()
        self._every = int(clearance_every)
        self._n = 0
        self._map_seq = -1
        self.map = None
        self._region: np.ndarray | None = None  # the reachable free area (nav.coverage.observable_free), made on first use

    def publish(self, snap: Any) -> None:
        self._n += 1
        pairs = self.truth.contact_pairs()
        new = pairs - self._contacts
        if new:
            self.record.collisions += len(new)
            self.record.collision_pairs |= new
        self._contacts = pairs
        if self._n % self._every == 0 and snap.truth is not None:
            self._clearance(snap.truth.pose)
        if snap.map is not None and snap.map_seq != self._map_seq:
            self._map_seq, self.map = snap.map_seq, snap.map
            self.record.coverage.append((float(snap.t), self.coverage(snap.map)))

    def _clearance(self, truth: np.ndarray) -> None:
        hx, hy = self._body_half
        corners = se2.transform_points(truth, np.array([[hx, hy], [hx, -hy], [-hx, hy], [-hx, -hy]]))
        pts = np.vstack([self.truth.feet_xy(), corners])
        g = self.world.grid
        rc = g.world_to_cell(pts)
        h, w = g.shape
        ok = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
        if ok.any():
            d = self._wall_dist[rc[ok, 0], rc[ok, 1]] - self._radius[ok]
            self.record.min_clearance_m = min(self.record.min_clearance_m, float(d.min()))

    def coverage(self, grid: Any = None) -> float:
        """Share of the world's reachable free area that ``grid`` (default: the latest map) knows (nav.coverage)."""
        m, g = grid if grid is not None else self.map, self.world.grid
        if m is None:
            return 0.0
        return mapped_free_share(g.data, g.resolution, g.origin, m.data, m.resolution, m.origin,
                                 region=self.reachable_free(), wall_tolerance_cells=1)

    def reachable_free(self) -> np.ndarray:
        """(H, W) bool of the world's raster: free cells the lidar sees from somewhere the body fits."""
        if self._region is None:
            g, desc = self.world.grid, self.description
            start = g.world_to_cell(np.asarray(self.world.spawn, dtype=float)[None, :2])[0]
            self._region = observable_free(g.data, g.resolution, start, footprint_radius_m(desc), float(desc.lidar.range_max_m))
        return self._region

    def metrics(self) -> dict:
        r = self.record
        out = {"collisions": r.collisions, "collision_pairs": sorted(r.collision_pairs), "min_clearance_m": r.min_clearance_m}
        if r.coverage:
            out["coverage_final"] = r.coverage[-1][1]
            out["coverage_vs_time"] = [[round(a, 2), round(b, 4)] for a, b in r.coverage]
            t95 = next((t for t, c in r.coverage if c >= 0.95), None)
            out["time_to_95_s"] = t95
        return out

    def close(self) -> None:
        pass
