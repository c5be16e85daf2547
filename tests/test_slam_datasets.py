"""The SLAM engine on real datasets: MIT CSAIL, Intel and the Freiburg hospital (Kuemmerle et al. 2009
relations) from data/datasets.

Bounds are issue 14's CI bars (the benchmark, scripts/bench_slam.py, holds the stricter goals):
MIT CSAIL <= 0.035 m, Intel <= 0.025 m; Cartographer published 0.0319 m and 0.0229 m. The hospital's
whole-log bar (<= 0.5 m) is not met yet: its test covers the first 1800 s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import se2
from slam import SlamConfig, SlamEngine
from slam.carmen import load_log
from slam.evaluation import evaluate_relations_file, relations_error

DATASETS = Path(__file__).resolve().parents[1] / "data" / "datasets"  # the logs in the repository (data/datasets/README.md)


def run_carmen(scans: list) -> tuple[SlamEngine, np.ndarray, np.ndarray]:
    """The one CARMEN preset over ``scans`` with their odometry, as `spider slam` runs a log: (engine, stamps, poses)."""
    engine = SlamEngine(SlamConfig.for_carmen(), initial_pose=np.zeros(3))
    for scan in scans:
        engine.add_scan(scan, odom_pose=scan.odom_pose)
    engine.finish()
    stamps, poses = engine.trajectory()
    return engine, stamps, poses


def test_mit_csail_full_log_meets_the_relations_accuracy() -> None:
    """Accuracy only: the speed (wall time, scans/s, peak memory) is scripts/bench_slam.py's, since a
    wall-clock bound here measures whatever else the machine runs (150 MIT scans took 206 s at load 12)."""
    scans, _ = load_log(DATASETS / "mit-csail.clf.gz")
    engine, stamps, poses = run_carmen(scans)
    np.testing.assert_array_equal(stamps, [s.stamp for s in scans])  # a pose for every scan, in order
    r = evaluate_relations_file(stamps, poses, DATASETS / "mit-csail.relations")
    assert r["count"] == 1172 and r["interpolated"] == 0
    assert r["trans_mean"] <= 0.035, r
    assert r["rot_mean_deg"] <= 0.6, r
    assert engine.loop_closures > 0


def test_intel_full_log_with_odometry_meets_the_relations_accuracy() -> None:
    """13631 scans (2691 s of data; about 1.5 min on an idle core): the stamps jump backwards 631 times, the
    rooms are cluttered, the loops many; the loop closures hold the map to Cartographer's class."""
    scans, _ = load_log(DATASETS / "intel.log.gz")
    engine, stamps, poses = run_carmen(scans)
    r = evaluate_relations_file(stamps, poses, DATASETS / "intel.relations")
    assert r["count"] == 2984, r
    assert r["trans_mean"] <= 0.025, r
    assert r["rot_mean_deg"] <= 0.5, r
    assert engine.loop_closures > 100


def test_fr_clinic_first_return_is_closed_by_the_wide_loop_tier_and_beats_odometry() -> None:
    """The Freiburg hospital's first 1800 s of relations (2642 of 6917 scans; the whole log takes 6-10 min on
    this shared box, too long for CI; scripts/bench_slam.py runs it): the robot comes back after 420 m of
    travel 7 m and 5 deg off (front end alone), beyond the normal 5 m loop window. The wide tier
    (slam/loop_cluster.py) finds it and the vote trusts it: the return's relations go from 7 m to
    decimetres and the part beats the odometry (measured 0.084 m against 0.190 m). The whole log is
    still 1.05 m (later returns 21-48 m off are not closed): docs/slam.md."""
    scans, _ = load_log(DATASETS / "fr-clinic.log.gz")
    rel = np.loadtxt(DATASETS / "fr-clinic.relations")
    end = rel[0, 0] + 1800.0
    part = [s for s in scans if s.stamp <= end]
    assert len(part) == 2642
    engine, stamps, poses = run_carmen(part)
    sel = rel[rel[:, 1] <= end]
    r = relations_error(stamps, poses, sel[:, 0], sel[:, 1], sel[:, [2, 3, 7]])
    odom = relations_error(stamps, np.array([s.odom_pose for s in part]), sel[:, 0], sel[:, 1], sel[:, [2, 3, 7]])
    assert r["count"] == len(sel) == 1071, r
    assert r["trans_mean"] <= 0.15 and r["trans_mean"] < odom["trans_mean"], (r, odom["trans_mean"])
    first_return = np.abs(sel[:, 1] - sel[:, 0]) > 1000.0
    errors = []
    for t1, t2, x, y, _, _, _, yaw in sel[first_return]:
        i, j = int(np.argmin(np.abs(stamps - t1))), int(np.argmin(np.abs(stamps - t2)))
        e = se2.relative(np.array([x, y, yaw]), se2.relative(poses[i], poses[j]))
        errors.append(np.hypot(e[0], e[1]))
    assert len(errors) >= 50
    assert np.mean(errors) <= 0.5, f"first return {np.mean(errors):.2f} m (front end alone 7 m)"
    assert engine.glob.wide_clusters >= 1
