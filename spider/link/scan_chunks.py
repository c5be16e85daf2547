"""Lidar scans across the link: split into chunks that fit a datagram, reassembled whole or not at all.

A chunk body: {"id": scan id, "i": chunk index, "n": chunks, "t": stamp [s robot clock],
"a": angles float32 [rad], "r": ranges float32 [m] (NaN kept), "o": offsets float32 [s],
"q": quality uint8} (raw little-endian bytes). SAMPLES_PER_CHUNK = 64 keeps a chunk near 900 bytes
with headers and signature. An incomplete scan (a chunk lost) is dropped, never half-used.
"""

from __future__ import annotations

import numpy as np

from spider.robot.hal import LidarScan

SAMPLES_PER_CHUNK = 64
MAX_CHUNKS = 64  # 4096 samples per revolution at most


def scan_to_chunks(scan: LidarScan, scan_id: int) -> list[dict]:
    n = len(scan.angles)
    count = max(1, -(-n // SAMPLES_PER_CHUNK))
    if count > MAX_CHUNKS:
        raise ValueError(f"scan of {n} samples needs more than {MAX_CHUNKS} chunks")
    out = []
    for i in range(count):
        s = slice(i * SAMPLES_PER_CHUNK, (i + 1) * SAMPLES_PER_CHUNK)
        out.append({
            "id": scan_id, "i": i, "n": count, "t": float(scan.stamp),
            "a": scan.angles[s].astype("<f4").tobytes(), "r": scan.ranges[s].astype("<f4").tobytes(),
            "o": scan.offsets[s].astype("<f4").tobytes(), "q": scan.quality[s].astype(np.uint8).tobytes(),
        })
    return out


def _chunk_arrays(body: dict) -> tuple[np.ndarray, ...]:
    """Decode one chunk's arrays; ValueError if the body is malformed."""
    try:
        a, r, o, q = (body[k] for k in "aroq")
        if not all(isinstance(x, bytes) for x in (a, r, o, q)):
            raise TypeError
        arrays = (np.frombuffer(a, "<f4"), np.frombuffer(r, "<f4"), np.frombuffer(o, "<f4"), np.frombuffer(q, np.uint8))
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError("malformed scan chunk") from exc
    if len({len(x) for x in arrays}) != 1 or not np.all(np.isfinite(arrays[0])) or not np.all(np.isfinite(arrays[2])):
        raise ValueError("scan chunk arrays disagree or are not finite")
    return arrays


class ScanAssembler:
    """Collects chunks per scan id; yields a LidarScan once all chunks of one scan are in."""

    def __init__(self, keep: int = 3):
        self.keep = keep  # scans in progress at once (chunks of neighbours may interleave)
        self._parts: dict[int, dict] = {}
        self.completed = 0
        self.incomplete_dropped = 0

    def add(self, body: dict) -> LidarScan | None:
        """Add a chunk body; returns the scan it completes, else None. ValueError if malformed."""
        try:
            sid, i, n, t = int(body["id"]), int(body["i"]), int(body["n"]), float(body["t"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError("malformed scan chunk header") from exc
        if not (0 <= i < n <= MAX_CHUNKS) or not np.isfinite(t):
            raise ValueError("scan chunk index out of range")
        arrays = _chunk_arrays(body)
        part = self._parts.setdefault(sid, {"n": n, "t": t, "chunks": {}})
        if part["n"] != n:
            raise ValueError("scan chunk count changed within one scan")
        part["chunks"][i] = arrays
        if len(part["chunks"]) == n:
            del self._parts[sid]
            self.completed += 1
            cols = [np.concatenate([part["chunks"][k][c] for k in range(n)]) for c in range(4)]
            return LidarScan(stamp=part["t"], angles=cols[0].astype(float), ranges=cols[1].astype(float),
                             offsets=cols[2].astype(float), quality=cols[3].copy())
        while len(self._parts) > self.keep:  # the oldest unfinished scan lost a chunk
            del self._parts[min(self._parts)]
            self.incomplete_dropped += 1
        return None
