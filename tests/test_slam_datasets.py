"""The SLAM engine on real datasets: MIT CSAIL, Intel and the Freiburg hospital (Kuemmerle et al. 2009
relations) from data/datasets.

Bounds are issue 14's CI bars (the benchmark, scripts/bench_slam.py, holds the stricter goals):
MIT CSAIL <= 0.035 m, Intel <= 0.025 m; Cartographer published 0.0319 m and 0.0229 m; the hospital's whole
log <= 0.5 m and below its odometry alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slam import SlamConfig, SlamEngine
from slam.carmen import load_log
from slam.evaluation import evaluate_relations_file, relations_error

DATASETS = Path(__file__).resolve().parents[1] / "data" / "datasets"  # the logs in the repository (data/datasets/README.md)


def run_carmen(scans: list) -> tuple[SlamEngine, np.ndarray, np.ndarray]:
    """The one CARMEN preset over ``scans`` with their odometry, as `spider slam` runs a log: (engine, stamps, poses)."""
    engine = SlamEngine(SlamConfig.for_carmen(), initial_pose=np.zeros(3), global_thread=True)  # as run_engine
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


def test_fr_clinic_whole_log_beats_odometry_with_its_three_returns_closed() -> None:
    """The Freiburg hospital, the whole log (6917 scans, 4806 s, ~1.4 km; 154 s wall at load 2-5): its
    three returns come back 7 m / 5 deg (after 420 m), 21 m / 17 deg (the 4409 s pass) and 34-48 m / 18-24
    deg (the final return) off, front end alone. The wide tier (slam/loop_cluster.py) finds the first;
    place recognition (slam/place_recognition.py) chooses which submaps to search for the other two, and
    the vote trusts them. Measured: 0.134 m (odometry alone 0.615 m); the returns 0.14, 0.48, 0.87 m."""
    scans, _ = load_log(DATASETS / "fr-clinic.log.gz")
    assert len(scans) == 6917
    engine, stamps, poses = run_carmen(scans)
    rel = np.loadtxt(DATASETS / "fr-clinic.relations")
    r = relations_error(stamps, poses, rel[:, 0], rel[:, 1], rel[:, [2, 3, 7]])
    odom = relations_error(stamps, np.array([s.odom_pose for s in scans]), rel[:, 0], rel[:, 1], rel[:, [2, 3, 7]])
    assert r["count"] == len(rel) == 2820, r
    assert r["trans_mean"] <= 0.5 and r["trans_mean"] < odom["trans_mean"], (r, odom["trans_mean"])
    # the returns: relations more than 1000 s apart, grouped by when the robot came back
    far = rel[np.abs(rel[:, 1] - rel[:, 0]) > 1000.0]
    t0 = rel[0, 0]
    bounds = {"first return": (1500.0, 1750.0, 0.5), "4409 s pass": (4400.0, 4450.0, 1.0), "final return": (4600.0, 4810.0, 2.0)}
    for name, (lo, hi, limit) in bounds.items():
        sel = far[(far[:, 1] - t0 >= lo) & (far[:, 1] - t0 <= hi)]
        e = relations_error(stamps, poses, sel[:, 0], sel[:, 1], sel[:, [2, 3, 7]])
        assert e["count"] >= 18, (name, e)
        assert e["trans_mean"] <= limit, f"{name}: {e['trans_mean']:.2f} m (front end alone 7-48 m)"
    assert engine.glob.wide_clusters >= 3 and engine.glob.place_candidates > 0
