"""A grid stored in fixed-size square tiles that exist only where something was written (the original
design's BigMap of MapChunks), so memory follows the area seen, not its bounding box.

``ChunkedGrid`` holds named layers (e.g. ``prob`` float32, ``sums`` float32 (.., 2), ``counts``
uint16). Tiles are TILE x TILE cells; tile (tc, tr) covers cells col in [tc T, (tc + 1) T), row in
[tr T, (tr + 1) T), in integer cell coordinates of any sign. Storage is a pool per layer,
(capacity, T, T, ...) arrays, plus a small dense directory (tile rows x tile cols of int32 slot
numbers, -1 = no tile) over the tiles' bounding box: a lookup is two integer divisions and one
read, and numba kernels take the pool and the directory as plain arrays (a Python dict of tiles
could not be read from numba). The directory costs 4 bytes per tile of bounding box, 1/4096 of a
dense float32 grid at T = 16. ``keys`` lists the (tc, tr) of every tile in allocation order.

Used by slam/occupancy_map.py (the final map: log-odds tiles filled by a numba ray kernel that
allocates tiles as rays reach them) and slam/probability_grid.py (a finished submap keeps only
its tiles; its dense arrays are rebuilt on demand, bit-identical). Dense exports are cropped
to a box the caller names (``to_dense``), e.g. the seen area, as a slam.GridMap needs.
"""

from __future__ import annotations

import numba
import numpy as np

TILE_SHIFT = 4
TILE = 1 << TILE_SHIFT  # [cells] per tile side: 16, 0.8 m at 0.05 m (hospital final map: 13.3 M cells in tiles for 10.8 M seen)
TILE_MASK = TILE - 1  # kernels on non-negative cells: tile = cell >> TILE_SHIFT, cell in tile = cell & TILE_MASK


class ChunkedGrid:
    """Named layers of an unbounded 2D grid in TILE x TILE tiles allocated where written."""

    def __init__(self, layers: dict[str, tuple], tile: int = TILE, capacity: int = 16) -> None:
        """layers: name -> (dtype, trailing shape) e.g. {"prob": (np.float32, ()), "sums": (np.float32, (2,))}."""
        if tile < 1:
            raise ValueError(f"tile must be >= 1 cell, got {tile}")
        self.tile = int(tile)
        self.specs = {name: (np.dtype(dt), tuple(extra)) for name, (dt, extra) in layers.items()}
        cap = max(int(capacity), 1)
        self.pools = {name: np.zeros((cap, tile, tile) + extra, dtype=dt) for name, (dt, extra) in self.specs.items()}
        self.keys = np.zeros((cap, 2), dtype=np.int64)  # (tc, tr) per slot
        self.count = np.zeros(1, dtype=np.int64)  # tiles in use (an array: numba kernels allocate through it)
        self.directory = np.full((0, 0), -1, dtype=np.int32)  # (tile rows, tile cols) -> slot
        self.dir_origin = np.zeros(2, dtype=np.int64)  # (tc0, tr0) of directory[0, 0]

    # ---- size ---------------------------------------------------------------------------------
    @property
    def tile_count(self) -> int:
        return int(self.count[0])

    @property
    def capacity(self) -> int:
        return len(self.keys)

    @property
    def nbytes(self) -> int:
        """Bytes held (pools at their capacity, keys, directory)."""
        return sum(p.nbytes for p in self.pools.values()) + self.keys.nbytes + self.directory.nbytes

    def tile_keys(self) -> np.ndarray:
        """(tile_count, 2) int64 (tc, tr) of the tiles in use."""
        return self.keys[: self.tile_count].copy()

    # ---- allocation ---------------------------------------------------------------------------
    def cover_tiles(self, tc_lo: int, tr_lo: int, tc_hi: int, tr_hi: int) -> None:
        """Grow the directory so tiles [tc_lo, tc_hi] x [tr_lo, tr_hi] (inclusive) have an entry."""
        th, tw = self.directory.shape
        c0, r0 = self.dir_origin
        if th and tw and tc_lo >= c0 and tr_lo >= r0 and tc_hi < c0 + tw and tr_hi < r0 + th:
            return
        if th == 0 or tw == 0:
            nc0, nr0, nc1, nr1 = tc_lo, tr_lo, tc_hi + 1, tr_hi + 1
        else:
            nc0, nr0 = min(tc_lo, c0), min(tr_lo, r0)
            nc1, nr1 = max(tc_hi + 1, c0 + tw), max(tr_hi + 1, r0 + th)
        new = np.full((nr1 - nr0, nc1 - nc0), -1, dtype=np.int32)
        if th and tw:
            new[r0 - nr0:r0 - nr0 + th, c0 - nc0:c0 - nc0 + tw] = self.directory
        self.directory, self.dir_origin = new, np.array([nc0, nr0], dtype=np.int64)

    def reserve(self, extra: int) -> None:
        """Make room for ``extra`` more tiles (pools grow by a quarter at least, so growth is rare)."""
        need = self.tile_count + int(extra)
        if need <= self.capacity:
            return
        cap = max(need, self.capacity + self.capacity // 4 + 1)
        for name, pool in self.pools.items():
            grown = np.zeros((cap,) + pool.shape[1:], dtype=pool.dtype)
            grown[: self.tile_count] = pool[: self.tile_count]
            self.pools[name] = grown
        keys = np.zeros((cap, 2), dtype=np.int64)
        keys[: self.tile_count] = self.keys[: self.tile_count]
        self.keys = keys

    def missing_in(self, tc_lo: int, tr_lo: int, tc_hi: int, tr_hi: int) -> int:
        """Tiles of the box (inclusive, inside the directory) that are not allocated yet."""
        c0, r0 = self.dir_origin
        return int(np.count_nonzero(self.directory[tr_lo - r0:tr_hi - r0 + 1, tc_lo - c0:tc_hi - c0 + 1] < 0))

    def prepare_box(self, c_lo: int, r_lo: int, c_hi: int, r_hi: int) -> None:
        """Directory entries and pool room for every tile a write into cells [c_lo, c_hi] x [r_lo, r_hi] may touch."""
        t = self.tile
        box = (c_lo // t, r_lo // t, c_hi // t, r_hi // t)
        self.cover_tiles(*box)
        self.reserve(self.missing_in(*box))

    def slot(self, tc: int, tr: int, create: bool = False) -> int:
        """Pool slot of tile (tc, tr); -1 if absent (or allocated when ``create``)."""
        c0, r0 = self.dir_origin
        th, tw = self.directory.shape
        inside = 0 <= tc - c0 < tw and 0 <= tr - r0 < th
        if inside and self.directory[tr - r0, tc - c0] >= 0:
            return int(self.directory[tr - r0, tc - c0])
        if not create:
            return -1
        self.cover_tiles(tc, tr, tc, tr)
        self.reserve(1)
        c0, r0 = self.dir_origin
        s = self.tile_count
        self.directory[tr - r0, tc - c0] = s
        self.keys[s] = (tc, tr)
        self.count[0] += 1
        return s

    # ---- dense <-> chunked --------------------------------------------------------------------
    @classmethod
    def from_dense(cls, arrays: dict[str, np.ndarray], col0: int, row0: int, keep: np.ndarray,
                   tile: int = TILE) -> "ChunkedGrid":
        """Tiles of dense layers whose cell [0, 0] is (col0, row0), for every tile where ``keep`` (H, W) has a True.

        Cells of a kept tile outside ``arrays`` are zero; nothing outside kept tiles is stored. Tiles are
        allocated in row-major tile order (a numba copy; a finished submap's 100-1000 tiles one by one in
        Python took 6 ms).
        """
        h, w = keep.shape
        specs = {name: (a.dtype, a.shape[2:]) for name, a in arrays.items()}
        t = int(tile)
        # tile index of each dense row/col (non-decreasing, so each tile's rows/cols are one run)
        tr = (np.arange(h) + row0) // t
        tc = (np.arange(w) + col0) // t
        tr_u, r_start = np.unique(tr, return_index=True)
        tc_u, c_start = np.unique(tc, return_index=True)
        used = np.zeros((len(tr_u), len(tc_u)), dtype=bool)
        if h and w:
            used = np.logical_or.reduceat(np.logical_or.reduceat(keep, r_start, axis=0), c_start, axis=1)
        n = int(used.sum())
        grid = cls(specs, tile=t, capacity=n or 1)
        if n:
            grid.cover_tiles(int(tc_u[0]), int(tr_u[0]), int(tc_u[-1]), int(tr_u[-1]))
            ii, jj = np.nonzero(used)
            grid.directory[tr_u[ii] - grid.dir_origin[1], tc_u[jj] - grid.dir_origin[0]] = np.arange(n, dtype=np.int32)
            grid.keys[:n, 0], grid.keys[:n, 1] = tc_u[jj], tr_u[ii]
            grid.count[0] = n
            for name, a in arrays.items():
                _tiles_from_dense(a.reshape(h, w, -1), col0, row0, grid.keys, n, t,
                                  grid.pools[name].reshape(grid.capacity, t, t, -1))
        return grid

    def to_dense(self, name: str, col0: int, row0: int, width: int, height: int, fill=0) -> np.ndarray:
        """Dense (height, width, ...) copy of layer ``name`` over cells [col0, col0 + width) x [row0, row0 + height)."""
        dt, extra = self.specs[name]
        out = np.full((height, width) + extra, fill, dtype=dt)
        t, pool = self.tile, self.pools[name]
        if out.size and self.tile_count:
            _tiles_to_dense(pool.reshape(len(pool), t, t, -1), self.keys, self.tile_count, t, col0, row0,
                            out.reshape(height, width, -1))
        return out

    def cell_bounds(self) -> tuple[int, int, int, int] | None:
        """(col_lo, row_lo, col_hi, row_hi) exclusive-high cell box of the allocated tiles, None if empty."""
        if self.tile_count == 0:
            return None
        k, t = self.keys[: self.tile_count], self.tile
        return int(k[:, 0].min() * t), int(k[:, 1].min() * t), int((k[:, 0].max() + 1) * t), int((k[:, 1].max() + 1) * t)


@numba.njit(cache=True, nogil=True)
def tile_slot(directory, dir_c0, dir_r0, keys, count, tile, c, r):  # noqa: ANN001
    """Slot of the tile holding cell (c, r), allocating it (the caller reserved room); -1 outside the directory."""
    tc, tr = c // tile, r // tile
    i, j = tr - dir_r0, tc - dir_c0
    if i < 0 or j < 0 or i >= directory.shape[0] or j >= directory.shape[1]:
        return -1
    s = directory[i, j]
    if s < 0:
        s = count[0]
        if s >= keys.shape[0]:
            return -1  # no room reserved: the caller's box was too small (never with prepare_box)
        directory[i, j] = s
        keys[s, 0], keys[s, 1] = tc, tr
        count[0] = s + 1
    return s


@numba.njit(cache=True, nogil=True)
def _tiles_to_dense(pool, keys, count, tile, col0, row0, out):  # noqa: ANN001
    """Copy tiles (cap, T, T, E) into out (H, W, E) whose cell [0, 0] is (col0, row0); parts outside are skipped."""
    height, width, extra = out.shape
    for s in range(count):
        tc, tr = keys[s, 0], keys[s, 1]
        ca, cb = max(tc * tile, col0), min((tc + 1) * tile, col0 + width)
        ra, rb = max(tr * tile, row0), min((tr + 1) * tile, row0 + height)
        for r in range(ra, rb):
            for c in range(ca, cb):
                for e in range(extra):
                    out[r - row0, c - col0, e] = pool[s, r - tr * tile, c - tc * tile, e]


@numba.njit(cache=True, nogil=True)
def _tiles_from_dense(dense, col0, row0, keys, count, tile, pool):  # noqa: ANN001
    """Copy the part of dense (H, W, E) (cell [0, 0] = (col0, row0)) each tile covers into the pool (cap, T, T, E)."""
    h, w, extra = dense.shape
    for s in range(count):
        tc, tr = keys[s, 0], keys[s, 1]
        ra, rb = max(tr * tile - row0, 0), min((tr + 1) * tile - row0, h)
        ca, cb = max(tc * tile - col0, 0), min((tc + 1) * tile - col0, w)
        for r in range(ra, rb):
            for c in range(ca, cb):
                for e in range(extra):
                    pool[s, r + row0 - tr * tile, c + col0 - tc * tile, e] = dense[r, c, e]
