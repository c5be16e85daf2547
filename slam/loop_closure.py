"""Loop closure: match a keyframe against a finished submap with branch-and-bound, then refine.

Hess et al. 2016 (Cartographer), sec. V: finished submaps get precomputed max-grids (here uint8,
``depth + 1`` levels, kept in an LRU cache bounded in count and in bytes (``cache_mb``: on the
hospital log 128 submaps' levels held 400 MB; the bytes bound keeps memory following the area
seen, slam/chunked_grid.py), so memory stays bounded on long runs); a node is searched
in a window around its current global estimate and accepted if the exact best score reaches
``min_score``; the lattice optimum is refined by point-to-line ICP on the submap (refine.py).
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from slam.config import LoopClosureConfig
from slam.correlative_matcher import MatchResult, match, max_grid_levels, to_uint8
from slam.refine import refine_pose
from slam.submap import Submap


class LoopClosureSearch:
    """Branch-and-bound node-to-submap matcher with a bounded cache of precomputed grids."""

    def __init__(self, cfg: LoopClosureConfig | None = None) -> None:
        self.cfg = cfg = cfg or LoopClosureConfig()
        self.search_depth, self.min_score, self.cache_size = cfg.search_depth, cfg.min_score, cfg.cache_submaps
        self.cache_bytes = int(cfg.cache_mb * 2**20)
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._cached_bytes = 0
        self.searches = 0

    def levels(self, submap: Submap) -> np.ndarray:
        """Precomputed max-grids (depth + 1, H, W) uint8 of a finished submap (cached)."""
        lv = self._cache.get(submap.index)
        if lv is None:
            lv = max_grid_levels(to_uint8(submap.grid.prob), self.search_depth)
            self._cache[submap.index] = lv
            self._cached_bytes += lv.nbytes
            while len(self._cache) > 1 and (len(self._cache) > self.cache_size or self._cached_bytes > self.cache_bytes):
                self._cached_bytes -= self._cache.popitem(last=False)[1].nbytes
        else:
            self._cache.move_to_end(submap.index)
        return lv

    def search(self, submap: Submap, points: np.ndarray, initial_pose: np.ndarray, linear_window_m: float,
               angular_window_rad: float, min_score: float | None = None,
               search_points: np.ndarray | None = None) -> MatchResult:
        """Pose (3,) of ``points`` (K, 2, sensor frame) in the submap frame, if one scores >= min_score.

        search_points: a sparser set for the branch-and-bound stage (default ``points``); the
        refinement always uses ``points``.
        """
        self.searches += 1
        grid = submap.grid
        coarse = points if search_points is None else search_points
        result = match(self.levels(submap), grid.origin, grid.resolution, coarse, initial_pose,
                       linear_window_m, angular_window_rad, self.min_score if min_score is None else min_score)
        if not result.found:
            return result
        cfg = self.cfg
        refined = refine_pose(grid, points, result.pose, None, cfg.refine_translation_weight, cfg.refine_rotation_weight,
                              cfg.refine_iterations)
        return MatchResult(refined, result.score, True)
