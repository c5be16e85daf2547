"""The CARMEN logs by scan matching alone (`spider slam --no-odometry`): Intel's jumping stamps, MIT's fast turns."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slam import SlamConfig, SlamEngine
from slam.carmen import load_log
from slam.evaluation import evaluate_relations_file

DATASETS = Path(__file__).resolve().parents[1] / "data" / "datasets"  # the logs in the repository (data/datasets/README.md)


def run_without_odometry(log: str, max_scans: int | None = None) -> tuple[SlamEngine, np.ndarray, np.ndarray]:
    scans, _ = load_log(DATASETS / log)
    engine = SlamEngine(SlamConfig.for_carmen_no_odometry(), initial_pose=np.zeros(3))
    for scan in scans[:max_scans]:
        engine.add_scan(scan, odom_pose=scan.odom_pose)  # ignored: use_odometry is False in the preset
    engine.finish()
    stamps, poses = engine.trajectory()
    return engine, stamps, poses


def test_intel_stamps_jump_backwards_and_by_seconds_yet_the_first_2500_scans_match_without_odometry() -> None:
    scans, _ = load_log(DATASETS / "intel.log.gz")
    dt = np.diff([s.stamp for s in scans[:2500]])
    assert (dt <= 0).sum() > 50 and dt.max() > 1.0  # the stamps a per-second velocity trips over
    engine, stamps, poses = run_without_odometry("intel.log.gz", 2500)
    r = evaluate_relations_file(stamps, poses, DATASETS / "intel.relations")
    assert r["count"] > 300, r
    assert r["trans_mean"] <= 0.03, r
    assert r["rot_mean_deg"] <= 0.5, r
    assert engine.loop_closures > 0


def test_mit_csail_without_odometry_meets_the_relations_accuracy_of_the_odometry_run() -> None:
    engine, stamps, poses = run_without_odometry("mit-csail.clf.gz")
    r = evaluate_relations_file(stamps, poses, DATASETS / "mit-csail.relations")
    assert r["count"] == 1172
    assert r["trans_mean"] <= 0.05, r
    assert r["rot_mean_deg"] <= 1.0, r
    assert engine.loop_closures > 0
