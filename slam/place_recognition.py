"""Place recognition: which old places look like this one, whatever the drift (Scan Context, Kim & Kim 2018).

The wide loop tier (slam/loop_cluster.py) can search a submap tens of metres around the graph's
estimate, but with ~50 submaps inside the drift bound it cannot search them all for every keyframe;
tried least recently first, the right one comes round too rarely for a short pass to gather the
three agreeing matches the vote needs. A descriptor ranks the candidates, so the few searches go to
the submaps that look like the current place.

Descriptor: Scan Context on a *local cloud*, not one scan: the end points of the keyframes within
``window_m`` of travel on both sides of a keyframe, in that keyframe's frame (a 180 deg laser sees half
a place; the neighbourhood sees most of it, and seen the same way from either pass). Polar cells
(``rings`` x ``sectors`` up to ``max_range_m``) hold 1 where a point fell. Rotation invariance comes
from the ring key (the share of occupied sectors per ring), used as a cheap prefilter, and from the
column-shift search of the full distance (cosine distance of the sector columns, best over all
circular shifts, computed by FFT), which also gives the heading between the two frames.
"""

from __future__ import annotations

import numpy as np


def scan_context(points: np.ndarray, rings: int, sectors: int, max_range_m: float) -> np.ndarray:
    """(rings, sectors) float32 occupancy of points (N, 2) [m] around the origin; sector 0 at +x, CCW."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    r = np.hypot(pts[:, 0], pts[:, 1])
    keep = (r < max_range_m) & (r > 0)
    ring = (r[keep] * (rings / max_range_m)).astype(np.int64)
    sector = ((np.arctan2(pts[keep, 1], pts[keep, 0]) + np.pi) * (sectors / (2 * np.pi))).astype(np.int64) % sectors
    out = np.zeros((rings, sectors), dtype=np.float32)
    out[np.minimum(ring, rings - 1), sector] = 1.0
    return out


def ring_key(desc: np.ndarray) -> np.ndarray:
    """(..., rings) share of occupied sectors per ring: invariant to the heading."""
    return np.asarray(desc, dtype=np.float32).mean(axis=-1)


def _columns(desc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit-norm sector columns (..., R, S) and which columns are non-empty (..., S)."""
    norm = np.sqrt((desc * desc).sum(axis=-2))
    unit = desc / np.where(norm > 0, norm, 1.0)[..., None, :]
    return unit, (norm > 0).astype(np.float32)


def distances(query: np.ndarray, candidates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scan Context distance of ``query`` (R, S) to each of ``candidates`` (C, R, S) and the best shift.

    distance = 1 - mean cosine similarity of the columns non-empty in both, at the circular shift of
    the candidate's sectors that minimises it (0 = the same place, 1 = nothing in common). shift (C,)
    in sectors: query column j matches candidate column j + shift, so the query frame is turned by
    +shift * 2 pi / S against the candidate's (``shift_to_yaw``).
    """
    q, qv = _columns(np.asarray(query, dtype=np.float32))
    c, cv = _columns(np.asarray(candidates, dtype=np.float32))
    s = q.shape[-1]
    # circular cross-correlation along the sectors: sum_j sum_r q[r, j] c[r, j + shift]
    fq, fc = np.fft.rfft(q, axis=-1), np.fft.rfft(c, axis=-1)
    sim = np.fft.irfft((np.conj(fq)[None] * fc).sum(axis=1), n=s, axis=-1)
    both = np.fft.irfft(np.conj(np.fft.rfft(qv))[None] * np.fft.rfft(cv, axis=-1), n=s, axis=-1)
    dist = 1.0 - sim / np.maximum(both, 1.0)
    dist = np.where(both >= 0.5, dist, 1.0)  # nothing in common at that shift
    shift = np.argmin(dist, axis=-1)
    return dist[np.arange(len(dist)), shift], shift


def shift_to_yaw(shift: np.ndarray, sectors: int) -> np.ndarray:
    """Heading [rad] of the query frame in the candidate's frame for a best shift (in sectors)."""
    yaw = np.asarray(shift, dtype=float) * (2 * np.pi / sectors)
    return np.arctan2(np.sin(yaw), np.cos(yaw))


class PlaceIndex:
    """Descriptors of keyframes (by keyframe index), searchable by ring key then full distance."""

    def __init__(self, rings: int, sectors: int, max_range_m: float) -> None:
        self.rings, self.sectors, self.max_range_m = rings, sectors, max_range_m
        self.keyframes: list[int] = []
        self._kf = np.zeros(0, dtype=np.int64)
        self._desc = np.zeros((0, rings, sectors), dtype=np.float32)
        self._keys = np.zeros((0, rings), dtype=np.float32)

    def __len__(self) -> int:
        return len(self.keyframes)

    def describe(self, points: np.ndarray) -> np.ndarray:
        """The descriptor (rings, sectors) of a local cloud (N, 2) in its keyframe's frame."""
        return scan_context(points, self.rings, self.sectors, self.max_range_m)

    def add(self, k: int, desc: np.ndarray) -> None:
        n = len(self.keyframes)
        if n == len(self._desc):  # grow by doubling
            grow = max(n, 64)
            self._desc = np.concatenate([self._desc, np.zeros((grow, self.rings, self.sectors), dtype=np.float32)])
            self._keys = np.concatenate([self._keys, np.zeros((grow, self.rings), dtype=np.float32)])
            self._kf = np.concatenate([self._kf, np.zeros(grow, dtype=np.int64)])
        self.keyframes.append(int(k))
        self._kf[n] = k
        self._desc[n] = desc
        self._keys[n] = ring_key(desc)

    def keyframe_array(self) -> np.ndarray:
        """(len(self),) keyframe indices in add order (a view)."""
        return self._kf[: len(self)]

    def query(self, desc: np.ndarray, eligible: np.ndarray, prefilter: int, top: int) -> list[tuple[int, float, float]]:
        """The ``top`` best (keyframe, distance, yaw [rad] of the query in its frame) among ``eligible``.

        eligible (len(self),) bool, in add order. The ``prefilter`` nearest by ring key (L1) get the
        full distance, as Scan Context's ring-key tree does.
        """
        idx = np.flatnonzero(np.asarray(eligible, dtype=bool)[: len(self)])
        if len(idx) == 0:
            return []
        key = ring_key(desc)
        if len(idx) > prefilter:
            d_key = np.abs(self._keys[idx] - key[None]).sum(axis=1)
            idx = idx[np.argpartition(d_key, prefilter - 1)[:prefilter]]
        dist, shift = distances(desc, self._desc[idx])
        order = np.argsort(dist, kind="stable")[:top]
        yaw = shift_to_yaw(shift[order], self.sectors)
        return [(self.keyframes[int(idx[i])], float(dist[i]), float(y)) for i, y in zip(order, yaw)]
