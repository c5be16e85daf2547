"""`spider slam` writes strict JSON: relations that match no scan give null statistics, never NaN."""

from __future__ import annotations

import json
from pathlib import Path

import msgpack
import numpy as np
import pytest

from spider.cli.main import main


def _refuse(token: str) -> float:
    raise ValueError(f"not JSON: {token}")


def _square_room_log(path: Path, scans: int = 10) -> None:
    """A robot standing in the middle of a 4 m square room: a spider msgpack log of ``scans`` revolutions."""
    angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    ranges = 2.0 / np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles)))
    offsets = np.linspace(0.0, 0.18, 360)
    pack = msgpack.Packer(use_bin_type=True).pack
    with open(path, "wb") as f:
        f.write(pack({"kind": "header", "format": "spider-log", "version": 1}))
        for k in range(scans):
            f.write(pack({"kind": "scan", "stamp": 0.2 * k, "angles": angles.astype("<f8").tobytes(),
                          "ranges": ranges.astype("<f8").tobytes(), "offsets": offsets.astype("<f8").tobytes(),
                          "quality": np.full(360, 40, np.uint8).tobytes(), "odom": [0.0, 0.0, 0.0],
                          "odom_cov": (1e-4 * np.eye(3)).ravel().tolist()}))


def test_relations_that_match_nothing_give_strict_json_with_nulls(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    log, rel = tmp_path / "room.msgpack", tmp_path / "far.relations"
    _square_room_log(log)
    rel.write_text("100.0 101.0 0.1 0 0 0 0 0\n200.0 201.0 0.1 0 0 0 0 0\n")  # stamps no scan has
    out = tmp_path / "out"
    assert main(["slam", str(log), "--out", str(out), "--relations", str(rel), "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text(), parse_constant=_refuse)
    assert metrics["relations_count"] == 0 and metrics["relations_missing"] == 2
    assert metrics["trans_mean"] is None and metrics["rot_mean_deg"] is None
    assert metrics["trans_std"] is None and metrics["rot_std_deg"] is None
    assert metrics["scans"] == 10
    assert "relations: none of 2 matched" in capsys.readouterr().err
    config = json.loads((out / "config.json").read_text(), parse_constant=_refuse)
    assert config["use_odometry"] is True


def test_the_one_json_writer_turns_every_non_finite_number_into_null() -> None:
    from spider.session.outputs import json_text

    data = {"a": np.float64("nan"), "b": [np.inf, 1, -np.inf], "c": np.array([1.5, np.nan]), "d": {"e": float("nan")}, "f": np.int64(3)}
    assert json.loads(json_text(data), parse_constant=_refuse) == {"a": None, "b": [None, 1, None], "c": [1.5, None], "d": {"e": None}, "f": 3}
