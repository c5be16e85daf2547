"""Link framing: version, sequence, timestamps, msgpack body, HMAC-SHA256 signature; and its checks.

Datagram (little-endian), never more than MAX_DATAGRAM_BYTES (1200: fits any path MTU):

    magic "SP" | version u8 | flags u8 | type u8 | link id u8 | seq u32 | stamp f64 | sign time u64
    | msgpack body | signature (8 bytes)

``stamp`` is the sender's monotonic clock [s] (latency on one machine); ``sign time`` [us since
the Unix epoch] must move forward per sender link id, as in MAVLink 2 message signing: the
signature is HMAC-SHA256(key, everything before it) truncated to 8 bytes (MAVLink: 6 bytes of
SHA-256(key + message)). A receiver accepts a link id's first datagram only if its sign time is
within ``max_clock_skew_s`` of its own wall clock (so old captures cannot be replayed after a
restart), then only strictly newer ones (one window per link id and message type, so a reordered
setpoint is not shadowed by a newer heartbeat). Duplicated, reordered and replayed datagrams are thus
dropped alike: "duplicate" when the sequence number was seen recently, else "stale".
Drop reasons: oversized, malformed, wrong_version, unsigned, bad_signature, clock_skew, stale,
duplicate, bad_type (and the body checks of the server/station: bad_body, nan, out_of_range, unsupported).
"""

from __future__ import annotations

import hashlib
import hmac
import math
import os
import struct
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Callable

import msgpack
import numpy as np

VERSION = 1
MAGIC = b"SP"
MAX_DATAGRAM_BYTES = 1200
SIGNATURE_BYTES = 8
FLAG_SIGNED = 0x01
HEADER = struct.Struct("<2sBBBBIdQ")  # magic, version, flags, type, link id, seq, stamp [s], sign time [us]


class MsgType(IntEnum):
    HEARTBEAT = 1  # station -> robot: I am here (not a command: does not feed the watchdog)
    SETPOINT = 2  # station -> robot: {"p": servo power, "q": 24 float64 [rad] or None}, absolute
    STATUS = 3  # robot -> station: robot time, power, watchdog, counters (also the robot's heartbeat)
    SCAN = 4  # robot -> station: one chunk of a lidar revolution (scan_chunks.py)
    LIDAR_MODE = 5  # station -> robot: {"n": request number, "rate": Hz or None, "sector": [start, end] rad or None}


@dataclass(frozen=True)
class Message:
    type: MsgType
    link_id: int
    seq: int
    stamp: float  # sender's monotonic clock [s]
    sign_us: int
    body: dict


def sign(key: bytes, data: bytes) -> bytes:
    return hmac.new(key, data, hashlib.sha256).digest()[:SIGNATURE_BYTES]


class Signer:
    """Packs and signs outgoing datagrams for one sender (thread-safe)."""

    def __init__(self, key: bytes, link_id: int | None = None, wall_clock: Callable[[], float] = time.time):
        self.key = key
        self.link_id = link_id if link_id is not None else 1 + os.urandom(1)[0] % 255
        self.seq = 0
        self._last_us = 0
        self._clock = wall_clock
        self._lock = threading.Lock()

    def pack(self, kind: MsgType, body: dict) -> bytes:
        payload = msgpack.packb(body, use_bin_type=True)
        with self._lock:
            self.seq = (self.seq + 1) & 0xFFFFFFFF
            self._last_us = max(self._last_us + 1, int(self._clock() * 1e6))
            head = HEADER.pack(MAGIC, VERSION, FLAG_SIGNED, int(kind), self.link_id, self.seq, time.monotonic(), self._last_us)
        data = head + payload
        out = data + sign(self.key, data)
        if len(out) > MAX_DATAGRAM_BYTES:
            raise ValueError(f"datagram of {len(out)} bytes exceeds {MAX_DATAGRAM_BYTES}")
        return out


class Verifier:
    """Checks incoming datagrams; returns the Message or None and counts the reason it was dropped."""

    def __init__(self, key: bytes, *, max_clock_skew_s: float = 60.0, wall_clock: Callable[[], float] = time.time):
        self.key = key
        self.max_skew_us = int(max_clock_skew_s * 1e6)
        self._clock = wall_clock
        self.counters: Counter[str] = Counter()  # "accepted" and one entry per drop reason
        self._last_us: dict[tuple[int, int], int] = {}
        self._recent: dict[tuple[int, int], deque[int]] = {}

    def drop(self, reason: str) -> None:
        self.counters[reason] += 1

    @property
    def dropped(self) -> int:
        return sum(n for r, n in self.counters.items() if r != "accepted")

    def accept(self, datagram: bytes) -> Message | None:
        reason, msg = self._check(datagram)
        if reason:
            self.counters[reason] += 1
            return None
        self.counters["accepted"] += 1
        return msg

    def _check(self, data: bytes) -> tuple[str | None, Message | None]:
        if len(data) > MAX_DATAGRAM_BYTES:
            return "oversized", None
        if len(data) < HEADER.size or data[:2] != MAGIC:
            return "malformed", None
        magic, version, flags, kind, link_id, seq, stamp, sign_us = HEADER.unpack_from(data)
        if version != VERSION:
            return "wrong_version", None
        if not flags & FLAG_SIGNED:
            return "unsigned", None
        if len(data) < HEADER.size + SIGNATURE_BYTES:
            return "malformed", None
        signed, signature = data[:-SIGNATURE_BYTES], data[-SIGNATURE_BYTES:]
        if not hmac.compare_digest(sign(self.key, signed), signature):
            return "bad_signature", None
        stream = (link_id, kind)  # one replay window per sender and message type
        last = self._last_us.get(stream)
        if last is None:
            if abs(sign_us - int(self._clock() * 1e6)) > self.max_skew_us:
                return "clock_skew", None
        elif sign_us <= last:
            return ("duplicate" if seq in self._recent[stream] else "stale"), None
        self._last_us[stream] = sign_us  # authentic and fresh: the replay window moves forward
        self._recent.setdefault(stream, deque(maxlen=64)).append(seq)
        try:
            body = msgpack.unpackb(signed[HEADER.size :], raw=False, strict_map_key=True)
        except Exception:  # msgpack raises several types (ExtraData, FormatError, ValueError, ...)
            return "malformed", None
        if not isinstance(body, dict):
            return "malformed", None
        try:
            kind = MsgType(kind)
        except ValueError:
            return "bad_type", None
        return None, Message(kind, link_id, seq, stamp, sign_us, body)


def lidar_mode_body(n: int, rate_hz: float | None, sector: tuple[float, float] | None) -> dict:
    """The LIDAR_MODE body: request number ``n`` (increasing per station; resent until the robot's
    status reports it handled), motor rate [Hz] or None (leave), sector [start, end] [rad, CCW in the
    sensor frame] or None (360 deg)."""
    return {"n": int(n), "rate": None if rate_hz is None else float(rate_hz),
            "sector": None if sector is None else [float(sector[0]), float(sector[1])]}


def parse_lidar_mode(body: dict) -> tuple[str | None, tuple[int, float | None, tuple[float, float] | None] | None]:
    """(drop reason, None) or (None, (n, rate_hz, sector)) for a LIDAR_MODE body: types checked
    ("bad_body") and every number finite ("nan"); ranges are the backend's to check."""
    n, rate, sector = body.get("n"), body.get("rate"), body.get("sector")
    if not isinstance(n, int) or isinstance(n, bool) or n < 0:
        return "bad_body", None
    numbers = []
    if rate is not None:
        if not isinstance(rate, (int, float)) or isinstance(rate, bool):
            return "bad_body", None
        numbers.append(float(rate))
    if sector is not None:
        if not isinstance(sector, list) or len(sector) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in sector):
            return "bad_body", None
        numbers += [float(v) for v in sector]
    if not all(math.isfinite(v) for v in numbers):
        return "nan", None
    return None, (n, None if rate is None else float(rate), None if sector is None else (float(sector[0]), float(sector[1])))


def description_fingerprint(desc: Any) -> str:
    """Hash of what the station's gait relies on: geometry and joint limits (not trims, boards)."""
    h = hashlib.sha256()
    for arr in (desc.mount_m, desc.yaw_rad, desc.joint_lower_rad, desc.joint_upper_rad):
        h.update(np.round(np.asarray(arr, dtype=float), 9).tobytes())
    h.update(repr((desc.coxa_m, desc.femur_m, desc.tibia_m)).encode())
    return h.hexdigest()[:12]


def header_fields(data: bytes) -> dict[str, Any] | None:
    """The unsigned header of a datagram (for test proxies and tools), or None if too short."""
    if len(data) < HEADER.size:
        return None
    magic, version, flags, kind, link_id, seq, stamp, sign_us = HEADER.unpack_from(data)
    return {"version": version, "flags": flags, "type": kind, "link_id": link_id, "seq": seq, "stamp": stamp, "sign_us": sign_us}
