"""Loop closure: match a keyframe against a finished submap with branch-and-bound, then refine.

Hess et al. 2016 (Cartographer), sec. V: finished submaps get precomputed max-grids (here uint8,
``depth + 1`` levels, kept in an LRU cache bounded in count and in bytes (``cache_mb``: on the
hospital log 128 submaps' levels held 400 MB; the bytes bound keeps memory following the area
seen, slam/chunked_grid.py), so memory stays bounded on long runs); a node is searched
in a window around its current global estimate and accepted if the exact best score reaches
``min_score``; the lattice optimum is refined by point-to-line ICP on the submap (refine.py).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np

from slam.config import LoopClosureConfig
from slam.correlative_matcher import MatchResult, match, max_grid_levels
from slam.refine import refine_pose
from slam.submap import Submap


class _Prepared(NamedTuple):
    """One search with its precomputed grids fetched (``LoopClosureSearch._prepare``), ready to match."""

    submap: Submap
    points: np.ndarray
    coarse: np.ndarray
    initial: np.ndarray
    linear_m: float
    angular_rad: float
    need: float  # acceptance score
    low: float  # branch-and-bound threshold (lower with the overlap check)


class LoopClosureSearch:
    """Branch-and-bound node-to-submap matcher with a bounded cache of precomputed grids.

    ``search_many`` runs several searches (precomputed grids, branch-and-bound, refinement: numba, GIL
    released) on ``search_threads`` threads at once. Each is a pure function of its inputs; the two caches
    it reads through (the max-grids here, the finished grids' dense arrays in probability_grid) are
    locked, and hold the same arrays whichever thread built them, so their order changes only what is
    rebuilt, not a result; counters are kept in the caller's thread. The results are those of the
    searches run one after the other.
    """

    def __init__(self, cfg: LoopClosureConfig | None = None) -> None:
        self.cfg = cfg = cfg or LoopClosureConfig()
        self.search_depth, self.min_score, self.cache_size = cfg.search_depth, cfg.min_score, cfg.cache_submaps
        self.cache_bytes = int(cfg.cache_mb * 2**20)
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._lock = threading.Lock()  # the cache is shared by search_many's threads
        self._cached_bytes = 0
        self.searches = 0
        self.overlap_accepted = 0  # matches accepted by their score on the submap's known cells
        self.threads = max(1, int(getattr(cfg, "search_threads", 1)))
        self._pool: ThreadPoolExecutor | None = None

    def levels(self, submap: Submap) -> np.ndarray:
        """Precomputed max-grids (depth + 1, H, W) uint8 of a finished submap (cached)."""
        with self._lock:
            lv = self._cache.get(submap.index)
            if lv is not None:
                self._cache.move_to_end(submap.index)
                return lv
        lv = max_grid_levels(submap.grid.prob_uint8(), self.search_depth)
        with self._lock:
            if submap.index not in self._cache:  # (another thread may have built the same one meanwhile)
                self._cache[submap.index] = lv
                self._cached_bytes += lv.nbytes
            while len(self._cache) > 1 and (len(self._cache) > self.cache_size or self._cached_bytes > self.cache_bytes):
                self._cached_bytes -= self._cache.popitem(last=False)[1].nbytes
        return lv

    def clear_cache(self) -> None:
        """Drop every precomputed grid (no more searches: the final optimisation and map need the memory)."""
        with self._lock:
            self._cache.clear()
            self._cached_bytes = 0

    def search(self, submap: Submap, points: np.ndarray, initial_pose: np.ndarray, linear_window_m: float,
               angular_window_rad: float, min_score: float | None = None,
               search_points: np.ndarray | None = None, overlap: bool = False) -> MatchResult:
        """Pose (3,) of ``points`` (K, 2, sensor frame) in the submap frame, if one scores >= min_score.

        search_points: a sparser set for the branch-and-bound stage (default ``points``); the
        refinement always uses ``points``. overlap: also accept a lower score if the points on the submap's
        known cells score high (``overlap_score``; config overlap_*).
        """
        return self.search_many([("search", (submap, points, initial_pose, linear_window_m, angular_window_rad,
                                              min_score, search_points, overlap))])[0]

    def search_wide(self, submap: Submap, points: np.ndarray, initial_pose: np.ndarray, linear_window_m: float,
                    angular_window_rad: float, min_score: float | None = None,
                    search_points: np.ndarray | None = None, overlap: bool = False) -> MatchResult:
        """``search`` over a window of up to tens of metres, clipped to the submap's grid.

        A robot pose off the submap's grid cannot be a revisit of it, so the square window around
        ``initial_pose`` is cut to the grid's extent and re-centred on what is left: the search is
        exact over the same poses at a fraction of the cost (Cartographer's global localisation
        searches the whole submap the same way). Without prior, re-centring changes no score.
        """
        return self.search_many([("wide", (submap, points, initial_pose, linear_window_m, angular_window_rad,
                                            min_score, search_points, overlap))])[0]

    def search_many(self, jobs: list[tuple[str, tuple]]) -> list[MatchResult]:
        """Results of several searches, each ("search" | "wide", the arguments of that method), in order.

        The branch-and-bound stages run on up to ``threads`` threads at once (the caller's one of them);
        the results equal those of calling the methods one after the other.
        """
        prepared = [self._prepare(*args) if kind == "search" else self._prepare_wide(*args) for kind, args in jobs]
        todo = [i for i, p in enumerate(prepared) if isinstance(p, _Prepared)]
        done: dict[int, tuple[MatchResult, bool]] = {}
        if self.threads > 1 and len(todo) > 1:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(self.threads - 1, thread_name_prefix="slam-search")
            futures = {i: self._pool.submit(self._run, prepared[i]) for i in todo[1:]}
            done[todo[0]] = self._run(prepared[todo[0]])
            done.update({i: f.result() for i, f in futures.items()})
        else:
            done = {i: self._run(prepared[i]) for i in todo}
        self.overlap_accepted += sum(int(done[i][1]) for i in todo)
        return [done[i][0] if i in done else p for i, p in enumerate(prepared)]

    def _run(self, p: _Prepared) -> tuple[MatchResult, bool]:
        """One prepared search: branch-and-bound, then refinement and the overlap check (any thread)."""
        return self._finish(p, self._match(p))

    def _prepare(self, submap: Submap, points: np.ndarray, initial_pose: np.ndarray, linear_window_m: float,
                 angular_window_rad: float, min_score: float | None = None,
                 search_points: np.ndarray | None = None, overlap: bool = False) -> _Prepared:
        self.searches += 1
        cfg = self.cfg
        coarse = points if search_points is None else search_points
        need = self.min_score if min_score is None else min_score
        low = min(need, cfg.overlap_search_min_score) if overlap and cfg.overlap_search_min_score > 0 else need
        return _Prepared(submap, points, coarse, initial_pose, linear_window_m, angular_window_rad, need, low)

    def _prepare_wide(self, submap: Submap, points: np.ndarray, initial_pose: np.ndarray, linear_window_m: float,
                      angular_window_rad: float, min_score: float | None = None,
                      search_points: np.ndarray | None = None, overlap: bool = False) -> _Prepared | MatchResult:
        shape = submap.grid.shape  # the max-grids' (H, W), without building them
        lo = submap.grid.origin
        hi = lo + np.array([shape[1], shape[0]]) * submap.grid.resolution
        a = np.maximum(initial_pose[:2] - linear_window_m, lo)
        b = np.minimum(initial_pose[:2] + linear_window_m, hi)
        if np.any(b <= a):
            return MatchResult(np.asarray(initial_pose, dtype=float).copy(), 0.0, False)
        centre = np.array([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), float(initial_pose[2])])
        half = float(0.5 * np.max(b - a))
        return self._prepare(submap, points, centre, half, angular_window_rad, min_score, search_points, overlap)

    def _match(self, p: _Prepared) -> MatchResult:
        """The branch-and-bound stage (its max-grids through the locked cache)."""
        grid = p.submap.grid
        return match(self.levels(p.submap), grid.origin, grid.resolution, p.coarse, p.initial, p.linear_m,
                     p.angular_rad, p.low)

    def _finish(self, p: _Prepared, result: MatchResult) -> tuple[MatchResult, bool]:
        """Refinement and the overlap check of a branch-and-bound result -> (result, accepted by overlap)."""
        if not result.found:
            return result, False
        cfg = self.cfg
        grid = p.submap.grid
        refined = refine_pose(grid, p.points, result.pose, None, cfg.refine_translation_weight, cfg.refine_rotation_weight,
                              cfg.refine_iterations)
        if result.score < p.need:
            known, mean = overlap_score(grid.prob, grid.origin, grid.resolution, p.points, refined)
            if known < cfg.min_overlap or mean < cfg.overlap_min_score:
                return MatchResult(refined, result.score, False), False
            return MatchResult(refined, result.score, True), True
        return MatchResult(refined, result.score, True), False


def overlap_score(prob: np.ndarray, origin: np.ndarray, resolution_m: float, points: np.ndarray,
                  pose: np.ndarray) -> tuple[float, float]:
    """(fraction of ``points`` (K, 2) on known cells (probability > 0), their mean probability) at ``pose`` (3,)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    x = pose[0] + c * points[:, 0] - s * points[:, 1]
    y = pose[1] + s * points[:, 0] + c * points[:, 1]
    col = np.floor((x - origin[0]) / resolution_m).astype(np.int64)
    row = np.floor((y - origin[1]) / resolution_m).astype(np.int64)
    h, w = prob.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    p = np.zeros(len(points))
    p[inside] = prob[row[inside], col[inside]]
    known = p > 0
    if not known.any():
        return 0.0, 0.0
    return float(known.mean()), float(p[known].mean())
