"""Probability grid of a submap: hit/miss odds updates along rays (Cartographer's range data inserter).

Each inserted scan multiplies the odds p / (1 - p) of its end-point cells by odds(p_hit) and of the
cells its rays cross by odds(p_miss); a cell is updated at most once per scan and hits win over
misses (Hess et al. 2016, sec. IV). 0 marks a cell never observed. The grid grows as scans arrive
(in blocks, so growth is rare); once finished (release_marks) it keeps only the 16 x 16 tiles its
scans reached (slam/chunked_grid.py), its probabilities as uint8 (p * 255, what the loop-closure
search matches against), and the point statistics of its hit cells (about 2 % of the cells seen),
and rebuilds the dense arrays on demand (a small LRU keeps the last few rebuilt): the same
statistics, the probabilities to 1/255. Per cell it
also keeps the mean sub-cell position of the end points that fell into it, so refinement (refine.py)
can match against points, not cell centres. data[row, col] covers x = origin_x + (col + 0.5) * res
(GridMap layout).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict

import numba
import numpy as np

from slam.chunked_grid import ChunkedGrid
from slam.correlative_matcher import to_uint8
from slam.raycast import ray_cells

GROW_BLOCK = 64  # [cells]
FINISHED_TILE = 16  # [cells] tiles of a finished grid (16: 10.5 M cells stored for 7.1 M seen on the hospital log; 32: 12.5 M)
DENSE_CACHE = 4  # finished grids whose dense arrays are kept rebuilt (a keyframe's batch searches up to 3 + 1 submaps)
_dense_cache: OrderedDict = OrderedDict()  # ProbabilityGrid -> (prob, sums, counts), most recent last
_dense_lock = threading.Lock()  # loop-closure searches refine on several threads (LoopClosureSearch.search_many)


def release_dense_cache() -> None:
    """Drop the rebuilt dense arrays of finished grids (they are rebuilt on demand)."""
    with _dense_lock:
        _dense_cache.clear()


@numba.njit(cache=True, nogil=True)
def _odds_update(p: float, factor: float, first: float, p_min: float, p_max: float) -> float:
    if p == 0.0:
        return first
    o = p / (1.0 - p) * factor
    q = o / (1.0 + o)
    return min(max(q, p_min), p_max)


@numba.njit(cache=True, nogil=True)
def _insert(prob, marks, sums, counts, mark, u0, v0, us, vs, p_hit, p_miss, p_min, p_max, insert_free):  # noqa: ANN001
    h, w = prob.shape
    hit_f = p_hit / (1.0 - p_hit)
    miss_f = p_miss / (1.0 - p_miss)
    for k in range(len(us)):
        c, r = int(math.floor(us[k])), int(math.floor(vs[k]))
        if 0 <= r < h and 0 <= c < w:
            if counts[r, c] < 60000:
                sums[r, c, 0] += us[k] - c
                sums[r, c, 1] += vs[k] - r
                counts[r, c] += 1
            if marks[r, c] != mark:
                marks[r, c] = mark
                prob[r, c] = _odds_update(prob[r, c], hit_f, p_hit, p_min, p_max)
    if not insert_free:
        return
    cap = 4 * (h + w)
    bc = np.empty(cap, dtype=np.int64)
    br = np.empty(cap, dtype=np.int64)
    for k in range(len(us)):
        n = ray_cells(u0, v0, us[k], vs[k], bc, br)
        for m in range(n - 1):
            c, r = bc[m], br[m]
            if 0 <= r < h and 0 <= c < w and marks[r, c] != mark:
                marks[r, c] = mark
                prob[r, c] = _odds_update(prob[r, c], miss_f, p_miss, p_min, p_max)


def _padded(a: np.ndarray, below: int, above: int, left: int, right: int) -> np.ndarray:
    """``a`` (H, W, ...) with zero rows below/above and zero columns left/right (np.pad's zeros).

    np.zeros comes from calloc (pages the kernel zeroes when first touched), so only the copied part is
    written now: np.pad wrote every cell of the grown grid on each growth.
    """
    h, w = a.shape[:2]
    out = np.zeros((h + below + above, w + left + right) + a.shape[2:], dtype=a.dtype)
    out[below:below + h, left:left + w] = a
    return out


class ProbabilityGrid:
    """A growable float32 probability grid (0 = unknown) in its own (submap) frame."""

    def __init__(self, resolution_m: float, p_hit: float = 0.55, p_miss: float = 0.49,
                 p_min: float = 0.12, p_max: float = 0.95) -> None:
        self.resolution = float(resolution_m)
        self.p_hit, self.p_miss, self.p_min, self.p_max = p_hit, p_miss, p_min, p_max
        self.origin = np.zeros(2)  # (x, y) of the lower-left corner of cell (0, 0) [m]
        self.chunks: ChunkedGrid | None = None  # a finished grid's tiles (then the dense arrays below are None)
        self.prob = np.zeros((0, 0), dtype=np.float32)  # (H, W)
        self._marks = np.zeros((0, 0), dtype=np.int32)
        self.sums = np.zeros((0, 0, 2), dtype=np.float32)  # (H, W, 2) summed (col, row) offsets in the cell [cells]
        self.counts = np.zeros((0, 0), dtype=np.uint16)  # (H, W) end points per cell
        self._inserted = 0
        self._lines: tuple | None = None  # refine.py's per-cell line normals (line_cache)

    def ensure_covers(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """Grow so that the box [lo, hi] (x, y) [m] lies inside the grid."""
        res = self.resolution
        if self.prob.size == 0:
            c0 = np.floor(lo / res / GROW_BLOCK) * GROW_BLOCK - GROW_BLOCK // 2
            c1 = np.ceil(hi / res / GROW_BLOCK) * GROW_BLOCK + GROW_BLOCK // 2
            self.origin = c0 * res
            w, h = (c1 - c0).astype(int)
            self.prob = np.zeros((h, w), dtype=np.float32)
            self._marks = np.zeros((h, w), dtype=np.int32)
            self.sums = np.zeros((h, w, 2), dtype=np.float32)
            self.counts = np.zeros((h, w), dtype=np.uint16)
            return
        h, w = self.prob.shape
        lo_c = np.floor((lo - self.origin) / res).astype(int)
        hi_c = np.floor((hi - self.origin) / res).astype(int)
        pad_lo = np.where(lo_c < 0, (-lo_c // GROW_BLOCK + 1) * GROW_BLOCK, 0)
        pad_hi = np.where(hi_c >= (w, h), ((hi_c - (w, h)) // GROW_BLOCK + 1) * GROW_BLOCK, 0)
        if not (pad_lo.any() or pad_hi.any()):
            return
        (c0, r0), (c1, r1) = pad_lo, pad_hi
        self.prob = _padded(self.prob, r0, r1, c0, c1)
        self._marks = _padded(self._marks, r0, r1, c0, c1)
        self.sums = _padded(self.sums, r0, r1, c0, c1)
        self.counts = _padded(self.counts, r0, r1, c0, c1)
        self.origin = self.origin - pad_lo * res

    def insert(self, sensor_xy: np.ndarray, points: np.ndarray, insert_free: bool = True) -> None:
        """Insert one scan: sensor position (2,) and its end points (K, 2), both in the grid frame [m]."""
        if len(points) == 0:
            return
        lo = np.minimum(points.min(axis=0), sensor_xy)
        hi = np.maximum(points.max(axis=0), sensor_xy)
        self.ensure_covers(lo, hi)
        self._inserted += 1
        uv = (points - self.origin) / self.resolution
        u0, v0 = (sensor_xy - self.origin) / self.resolution
        _insert(self.prob, self._marks, self.sums, self.counts, np.int32(self._inserted), float(u0), float(v0),
                np.ascontiguousarray(uv[:, 0]), np.ascontiguousarray(uv[:, 1]),
                self.p_hit, self.p_miss, self.p_min, self.p_max, insert_free)

    def line_cache(self, occupied_probability: float) -> tuple | None:
        """(stamp (H, W) int32, normal x, normal y (H, W) float64, version) for refine.py, while the grid grows.

        The refinement's line normal of a cell (a PCA of the occupied cell means in the 5 x 5 cells around
        it) is the same for every point, ICP iteration and scan until the next insertion: version =
        insertions so far, so an insertion (and a growth, which comes with one) invalidates every entry
        without a clear. Normals depend on the occupancy threshold: another one starts over. None once
        finished (the loop-closure search's rebuilt grids compute them each time).
        """
        if self.chunks is not None or self._inserted == 0:
            return None
        if self._lines is None or self._lines[0].shape != self._prob.shape or self._lines[3] != occupied_probability:
            h, w = self._prob.shape
            self._lines = (np.zeros((h, w), np.int32), np.empty((h, w)), np.empty((h, w)), occupied_probability)
        return (*self._lines[:3], self._inserted)

    def release_marks(self) -> None:
        """Drop the per-scan update marks and crop to the observed cells (once no more scans will be inserted)."""
        self._marks = np.zeros((0, 0), dtype=np.int32)
        self._lines = None
        seen = self.prob > 0
        if not seen.any():
            return
        rows, cols = np.flatnonzero(seen.any(axis=1)), np.flatnonzero(seen.any(axis=0))
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        self.prob = self.prob[r0:r1, c0:c1].copy()
        self.sums = self.sums[r0:r1, c0:c1].copy()
        self.counts = self.counts[r0:r1, c0:c1].copy()
        self.origin = self.origin + np.array([c0, r0]) * self.resolution
        # probabilities as uint8 (p * 255, as the loop-closure search uses them; 0 stays unknown since
        # p >= p_min > 0.5 / 255): a quarter of float32, and what the search needs
        self.chunks = ChunkedGrid.from_dense({"prob": to_uint8(self.prob)}, 0, 0, seen[r0:r1, c0:c1], tile=FINISHED_TILE)
        hit = np.flatnonzero(self.counts)  # end-point statistics exist only in hit cells
        self._hits = (hit.astype(np.int64), self.sums.reshape(-1, 2)[hit].copy(), self.counts.ravel()[hit].copy())
        self._shape = self._prob.shape
        self._prob = self._sums = self._counts = None

    def _dense(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(prob, sums, counts) of a finished grid, rebuilt from its tiles (LRU-cached)."""
        with _dense_lock:  # a pure cache: the arrays are the same whichever thread rebuilds them
            hit = _dense_cache.get(self)
            if hit is not None:
                _dense_cache.move_to_end(self)
        if hit is None:
            h, w = self._shape
            idx, sums_hit, counts_hit = self._hits
            sums = np.zeros((h, w, 2), dtype=np.float32)
            counts = np.zeros((h, w), dtype=np.uint16)
            sums.reshape(-1, 2)[idx] = sums_hit
            counts.ravel()[idx] = counts_hit
            hit = (self.chunks.to_dense("prob", 0, 0, w, h).astype(np.float32) * np.float32(1.0 / 255.0), sums, counts)
            with _dense_lock:
                _dense_cache[self] = hit
                while len(_dense_cache) > DENSE_CACHE:
                    _dense_cache.popitem(last=False)
        return hit

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the grid (of prob_uint8), without rebuilding a finished grid's arrays."""
        return tuple(self._shape) if self._prob is None else self._prob.shape

    def prob_uint8(self) -> np.ndarray:
        """Probabilities (H, W) as uint8 (p * 255, 0 = unknown): a finished grid's tiles as stored, no float copy."""
        if self.chunks is None:
            return to_uint8(self.prob)
        h, w = self._shape
        return self.chunks.to_dense("prob", 0, 0, w, h)

    # dense views: arrays while the grid grows, rebuilt from the tiles once it is finished
    @property
    def prob(self) -> np.ndarray:
        return self._dense()[0] if self._prob is None else self._prob

    @prob.setter
    def prob(self, value: np.ndarray) -> None:
        self._prob = value

    @property
    def sums(self) -> np.ndarray:
        return self._dense()[1] if self._sums is None else self._sums

    @sums.setter
    def sums(self, value: np.ndarray) -> None:
        self._sums = value

    @property
    def counts(self) -> np.ndarray:
        return self._dense()[2] if self._counts is None else self._counts

    @counts.setter
    def counts(self, value: np.ndarray) -> None:
        self._counts = value

    @property
    def nbytes(self) -> int:
        """Bytes of grid storage held (the dense arrays while growing, the tiles and hit cells once finished)."""
        if self.chunks is not None:
            return self.chunks.nbytes + sum(a.nbytes for a in self._hits)
        lines = 0 if self._lines is None else sum(a.nbytes for a in self._lines[:3])
        return self._prob.nbytes + self._sums.nbytes + self._counts.nbytes + self._marks.nbytes + lines

    @property
    def num_insertions(self) -> int:
        return self._inserted
