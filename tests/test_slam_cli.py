"""`spider slam`: a short prefix of the MIT CSAIL log writes every output; bad logs write nothing."""

from __future__ import annotations

import json
from pathlib import Path

import msgpack
import numpy as np
import pytest

from slam.carmen import load_log
from slam.evaluation import read_relations
from slam.map_io import read_map
from slam.tum import read_tum
from spider.cli.main import main

DATASETS = Path(__file__).resolve().parents[1] / "data" / "datasets"  # the logs in the repository (data/datasets/README.md)
MIT = DATASETS / "mit-csail.clf.gz"


def test_a_short_mit_prefix_writes_trajectory_map_and_metrics_that_parse(tmp_path: Path) -> None:
    out = tmp_path / "run"
    code = main(["slam", str(MIT), "--out", str(out), "--max-scans", "150", "--quiet",
                 "--relations", str(DATASETS / "mit-csail.relations")])
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "map.pgm", "map.png", "map.yaml", "metrics.json", "trajectory.tum"]
    stamps, poses = read_tum(out / "trajectory.tum")
    scans, _ = load_log(MIT)
    np.testing.assert_allclose(stamps, [s.stamp for s in scans[:150]], atol=1e-6)
    grid = read_map(out / "map.yaml")
    assert grid.occupied().sum() > 100 and (grid.data == 0).sum() > 1000
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scans"] == len(stamps) == 150
    assert metrics["data_s"] == pytest.approx(stamps[-1] - stamps[0])  # the span of the log that was run
    # Speed (scans_per_s, realtime_factor) is scripts/bench_slam.py's: on a loaded machine it measures the load.
    t1, t2, _ = read_relations(DATASETS / "mit-csail.relations")
    inside = (_near(t1, stamps) & _near(t2, stamps)).sum()  # relations with both ends in the prefix
    assert metrics["relations_count"] == inside > 0 and metrics["relations_missing"] == len(t1) - inside
    assert metrics["trans_mean"] < 0.1
    assert json.loads((out / "config.json").read_text())["use_odometry"] is True


def test_a_bad_log_fails_naming_the_line_and_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    good = [line for line in _mit_lines(40) if line.startswith("FLASER")]
    bad = tmp_path / "bad.log"
    bad.write_text("\n".join(good[:30] + [good[30][:200]] + good[31:]) + "\n")  # line 31 cut short
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("old")
    assert main(["slam", str(bad), "--out", str(out), "--quiet"]) == 2
    assert "bad.log:31: FLASER with 361 ranges needs 372 fields" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".slam-")] == []


def test_an_empty_log_and_a_bad_relations_file_write_nothing(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    empty = tmp_path / "empty.log"
    empty.write_text("")
    assert main(["slam", str(empty), "--out", str(tmp_path / "a"), "--quiet"]) == 2
    assert "empty.log: no FLASER" in capsys.readouterr().err
    rel = tmp_path / "bad.relations"
    rel.write_text("1 2 3\n")
    assert main(["slam", str(MIT), "--out", str(tmp_path / "b"), "--max-scans", "5", "--relations", str(rel), "--quiet"]) == 2
    assert "bad.relations:1: expected 8 fields" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_a_spider_msgpack_log_runs_with_its_spawn_pose(tmp_path: Path) -> None:
    scans, _ = load_log(MIT)
    log = tmp_path / "walk.msgpack"
    with open(log, "wb") as f:
        pack = msgpack.Packer(use_bin_type=True).pack
        f.write(pack({"kind": "header", "format": "spider-log", "version": 1, "spawn": [1.0, 2.0, 0.5]}))
        for s in scans[:40]:
            f.write(pack({"kind": "scan", "stamp": s.stamp, "angles": s.angles.astype("<f8").tobytes(),
                          "ranges": s.ranges.astype("<f8").tobytes(), "offsets": s.offsets.astype("<f8").tobytes(),
                          "quality": s.quality.tobytes(), "odom": s.odom_pose.tolist(), "odom_cov": (1e-4 * np.eye(3)).ravel().tolist()}))
    out = tmp_path / "run"
    assert main(["slam", str(log), "--out", str(out), "--quiet"]) == 0
    stamps, poses = read_tum(out / "trajectory.tum")
    assert len(stamps) == 40
    np.testing.assert_allclose(poses[0], [1.0, 2.0, 0.5], atol=1e-6)
    assert json.loads((out / "metrics.json").read_text())["kind"] == "spider"


def _near(t: np.ndarray, stamps: np.ndarray, tol_s: float = 1e-3) -> np.ndarray:
    """True where a time has a trajectory stamp within ``tol_s``."""
    i = np.clip(np.searchsorted(stamps, t), 1, len(stamps) - 1)
    return np.minimum(np.abs(stamps[i] - t), np.abs(stamps[i - 1] - t)) <= tol_s


def _mit_lines(n: int) -> list[str]:
    import gzip

    with gzip.open(MIT, "rt") as f:
        return [next(f).rstrip("\n") for _ in range(n)]
