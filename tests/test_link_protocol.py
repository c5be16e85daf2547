"""Link framing, signatures, replay window, scan chunking and key files."""

import os
import stat

import msgpack
import numpy as np
import pytest

from spider.errors import ConfigError
from spider.robot.hal import LidarScan
from spider.link.keys import default_key_path, fingerprint, load_key
from spider.link.protocol import HEADER, MAGIC, MAX_DATAGRAM_BYTES, MsgType, Signer, Verifier, sign
from spider.link.scan_chunks import ScanAssembler, scan_to_chunks

KEY = bytes(range(32))


def test_a_signed_datagram_round_trips_with_version_seq_and_timestamps():
    signer, verifier = Signer(KEY, link_id=9), Verifier(KEY)
    msg = verifier.accept(signer.pack(MsgType.SETPOINT, {"p": True, "q": None}))
    assert msg.type == MsgType.SETPOINT and msg.link_id == 9 and msg.seq == 1 and msg.body == {"p": True, "q": None}
    assert msg.stamp > 0 and msg.sign_us > 1.7e15
    assert verifier.counters == {"accepted": 1}


def test_every_datagram_stays_under_1200_bytes_or_is_refused():
    signer = Signer(KEY)
    with pytest.raises(ValueError, match="exceeds 1200"):
        signer.pack(MsgType.STATUS, {"x": b"\0" * 1200})


def test_sign_time_moves_forward_even_when_the_wall_clock_does_not():
    signer = Signer(KEY, wall_clock=lambda: 1.7e9)
    verifier = Verifier(KEY, wall_clock=lambda: 1.7e9)
    for _ in range(5):
        assert verifier.accept(signer.pack(MsgType.HEARTBEAT, {})) is not None


def test_duplicates_reordered_and_replayed_datagrams_are_dropped_by_reason():
    signer, verifier = Signer(KEY), Verifier(KEY)
    a, b, c = (signer.pack(MsgType.HEARTBEAT, {}) for _ in range(3))
    assert verifier.accept(a) and verifier.accept(c)
    assert verifier.accept(c) is None  # duplicate
    assert verifier.accept(b) is None  # reordered: older than c
    assert verifier.counters["duplicate"] == 1 and verifier.counters["stale"] == 1


def test_first_contact_with_an_old_timestamp_is_refused_as_a_replay():
    old = Signer(KEY, wall_clock=lambda: 1.7e9).pack(MsgType.HEARTBEAT, {})
    verifier = Verifier(KEY, wall_clock=lambda: 1.7e9 + 3600)
    assert verifier.accept(old) is None and verifier.counters["clock_skew"] == 1


CRAFT_WALL_S = 1.7e9  # crafted datagrams are signed at this wall time (built at collection, checked minutes later)


def craft(key, body=b"\x80", *, version=1, flags=1, kind=1, link_id=5, seq=1, sign_us=None, signature=None):
    head = HEADER.pack(MAGIC, version, flags, kind, link_id, seq, 0.0, sign_us or int(CRAFT_WALL_S * 1e6))
    data = head + body
    return data + (signature if signature is not None else (sign(key, data) if key else b""))


@pytest.mark.parametrize(
    "datagram, reason",
    [
        (b"\x93\x01\x02", "malformed"),
        (craft(KEY, b"\xc1\xc1\xc1"), "malformed"),  # invalid msgpack, correctly signed
        (craft(KEY, msgpack.packb([1, 2])), "malformed"),  # not a map
        (craft(KEY, version=2), "wrong_version"),
        (craft(None, flags=0), "unsigned"),
        (craft(bytes(32)), "bad_signature"),
        (craft(KEY, signature=b"\0" * 8), "bad_signature"),
        (craft(KEY, kind=99), "bad_type"),
        (craft(KEY, b"\xc4\xff\x01" + b"\0" * MAX_DATAGRAM_BYTES), "oversized"),
    ],
)
def test_bad_datagrams_are_dropped_and_counted_by_reason(datagram, reason):
    verifier = Verifier(KEY, wall_clock=lambda: CRAFT_WALL_S + 1.0)
    assert verifier.accept(datagram) is None
    assert verifier.counters == {reason: 1}


def test_random_bytes_never_pass():
    rng = np.random.default_rng(3)
    verifier = Verifier(KEY)
    for _ in range(500):
        assert verifier.accept(rng.integers(0, 256, rng.integers(0, 1300)).astype(np.uint8).tobytes()) is None
    assert verifier.counters["accepted"] == 0 and verifier.dropped == 500


def make_scan(n=360, seed=0):
    rng = np.random.default_rng(seed)
    ranges = rng.uniform(0.2, 8.0, n)
    ranges[::17] = np.nan
    return LidarScan(stamp=12.5, angles=np.linspace(0, 2 * np.pi, n, endpoint=False), ranges=ranges,
                     offsets=np.linspace(0, 0.18, n), quality=rng.integers(0, 64, n).astype(np.uint8))


def test_a_scan_is_chunked_into_datagrams_under_1200_bytes_and_reassembled_in_any_order():
    scan = make_scan()
    signer, verifier = Signer(KEY), Verifier(KEY)
    datagrams = [signer.pack(MsgType.SCAN, c) for c in scan_to_chunks(scan, 7)]
    assert len(datagrams) == 6 and max(map(len, datagrams)) < MAX_DATAGRAM_BYTES
    bodies = [verifier.accept(d).body for d in datagrams]
    asm = ScanAssembler()
    out = [asm.add(b) for b in bodies[::-1]]
    assert out[:-1] == [None] * 5
    got = out[-1]
    assert got.stamp == 12.5
    np.testing.assert_allclose(got.angles, scan.angles, rtol=1e-6)
    np.testing.assert_allclose(got.ranges, scan.ranges, rtol=1e-6)  # NaN where NaN
    np.testing.assert_array_equal(got.quality, scan.quality)


def test_an_incomplete_scan_is_dropped_not_half_used():
    asm = ScanAssembler(keep=1)
    first = scan_to_chunks(make_scan(seed=1), 1)
    for c in first[:-1]:
        assert asm.add(c) is None
    second = scan_to_chunks(make_scan(seed=2), 2)
    results = [asm.add(c) for c in second]
    assert results[-1] is not None and asm.incomplete_dropped == 1 and asm.completed == 1
    assert asm.add(first[-1]) is None  # the late chunk starts a new partial, never completes scan 1


def test_malformed_chunks_raise_value_error():
    chunk = scan_to_chunks(make_scan(), 3)[0]
    with pytest.raises(ValueError):
        ScanAssembler().add({**chunk, "r": b"\0\0"})
    with pytest.raises(ValueError):
        ScanAssembler().add({**chunk, "i": 9, "n": 2})


def test_key_file_is_created_owner_only_and_read_back(tmp_path, monkeypatch):
    monkeypatch.delenv("SPIDER_LINK_KEY", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    path = default_key_path()
    assert path == tmp_path / "spider" / "link.key"
    key = load_key()
    assert len(key) == 32 and stat.S_IMODE(path.stat().st_mode) == 0o600
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    assert load_key(path) == key and fingerprint(key) == fingerprint(load_key())


def test_the_key_location_can_be_set_by_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("SPIDER_LINK_KEY", str(tmp_path / "pair" / "robot1.key"))
    key = load_key()
    assert (tmp_path / "pair" / "robot1.key").read_text().strip() == key.hex()


def test_a_key_file_readable_by_others_is_refused(tmp_path):
    path = tmp_path / "link.key"
    load_key(path)
    os.chmod(path, 0o644)
    with pytest.raises(ConfigError, match="chmod 600"):
        load_key(path)


def test_a_missing_key_file_is_an_error_when_creation_is_off(tmp_path):
    with pytest.raises(ConfigError, match="pairing"):
        load_key(tmp_path / "none.key", create=False)
