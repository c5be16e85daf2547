"""Tests of the spider msgpack log reader against the run loop's writer (spider/observers/recorder.py)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import msgpack
import numpy as np
import pytest

from slam.spider_log import SpiderLogError, is_spider_log, load_log
from spider.robot.description import load_description
from spider.observers.recorder import MsgpackRecorder


def scan(stamp: float, n: int = 8) -> SimpleNamespace:
    ranges = np.linspace(0.5, 3.0, n)
    ranges[2] = np.nan
    return SimpleNamespace(stamp=stamp, angles=np.linspace(-np.pi, np.pi, n, endpoint=False), ranges=ranges,
                           offsets=np.linspace(0.0, 0.18, n), quality=np.full(n, 40, dtype=np.uint8))


def test_a_log_written_by_the_recorder_reads_back(tmp_path: Path) -> None:
    path = tmp_path / "run.msgpack"
    rec = MsgpackRecorder(path, description=load_description(), world="room", spawn=np.array([1.0, 2.0, 0.3]), seed=7)
    rec.scan(scan(0.5), np.array([1.0, 2.0, 0.3]), np.eye(3) * 1e-3, np.array([1.01, 2.0, 0.3]))
    rec.scan(scan(0.7), np.array([1.1, 2.0, 0.3]), np.eye(3) * 2e-3, None)
    rec.close()
    assert is_spider_log(path)
    header, scans = load_log(path)
    assert header["world"] == "room" and header["spawn"] == [1.0, 2.0, 0.3]
    assert [s.stamp for s in scans] == [0.5, 0.7]
    np.testing.assert_array_equal(scans[0].ranges, scan(0.5).ranges)
    np.testing.assert_allclose(scans[1].odom_pose, [1.1, 2.0, 0.3])
    np.testing.assert_allclose(scans[1].odom_cov, np.eye(3) * 2e-3)
    np.testing.assert_allclose(scans[0].truth_pose, [1.01, 2.0, 0.3])
    assert scans[0].quality.dtype == np.uint8


def test_separate_odom_records_attach_to_later_scans(tmp_path: Path) -> None:
    path = tmp_path / "log.msgpack"
    s = scan(1.0)
    pack = msgpack.Packer(use_bin_type=True).pack
    body = {"stamp": 1.0, "angles": s.angles.tobytes(), "ranges": s.ranges.tobytes(), "offsets": s.offsets.tobytes(), "quality": s.quality.tobytes()}
    path.write_bytes(pack({"type": "header", "format": "spider-log", "version": 1, "description": {}})
                     + pack({"type": "command", "stamp": 0.0, "text": "walk 0.1"})
                     + pack({"type": "odom", "stamp": 0.9, "pose": [0.5, 0.0, 0.1], "cov": [0.0] * 9})
                     + pack({"type": "scan", **body}))
    header, scans = load_log(path)
    np.testing.assert_allclose(scans[0].odom_pose, [0.5, 0.0, 0.1])


@pytest.mark.parametrize("tail, message", [
    (b"", "no scans"),
    ({"kind": "scan", "stamp": 1.0, "angles": b"\0" * 16, "ranges": b"\0" * 8, "offsets": b"\0" * 16, "quality": b"\0\0"}, "message 2: scan arrays differ"),
    ({"kind": "scan", "stamp": "x", "angles": b"", "ranges": b"", "offsets": b"", "quality": b""}, "message 2: missing or non-numeric 'stamp'"),
    ({"kind": "lidar"}, "message 2: unknown message kind 'lidar'"),
    (b"\x85\xa4kind\xa4scan", "message 2: truncated"),
])
def test_malformed_messages_are_named(tmp_path: Path, tail: object, message: str) -> None:
    path = tmp_path / "bad.msgpack"
    pack = msgpack.Packer(use_bin_type=True).pack
    head = pack({"kind": "header", "format": "spider-log", "version": 1})
    path.write_bytes(head + (tail if isinstance(tail, bytes) else pack(tail)))
    with pytest.raises(SpiderLogError, match=message):
        load_log(path)


def test_a_file_that_is_not_a_spider_log_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "other.msgpack"
    path.write_bytes(msgpack.packb({"kind": "header", "format": "rosbag"}))
    with pytest.raises(SpiderLogError, match="not a spider log"):
        load_log(path)
    (tmp_path / "empty").write_bytes(b"")
    assert not is_spider_log(tmp_path / "empty")
