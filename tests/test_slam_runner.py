"""SLAM runners: in step (every scan, deterministic) and threaded (bounded queue, oldest dropped and counted)."""

from __future__ import annotations

import numpy as np

from slam import SlamConfig, SlamEngine
from spider.robot.hal import LidarScan
from spider.estimators.slam_runner import InStepSlam, ThreadedSlam
from spider.runtime.stream import ScanEvent


def _box_scan(stamp: float, x: float, half_m: float = 2.0, n: int = 360) -> LidarScan:
    """A scan from (x, 0), heading 0, inside a square room of side 2 * half_m centred at the origin."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half_m - x) / c, np.where(c < 0, (-half_m - x) / c, np.inf))
        ty = np.where(s > 0, half_m / s, np.where(s < 0, -half_m / s, np.inf))
    return LidarScan(stamp, a, np.minimum(tx, ty), np.zeros(n), np.full(n, 40, dtype=np.uint8))


def _scans(k: int) -> list[tuple[LidarScan, np.ndarray]]:
    return [(_box_scan(0.2 * i, 0.01 * i), np.array([0.01 * i, 0.0, 0.0])) for i in range(k)]


def test_in_step_runner_processes_every_scan_in_order():
    runner = InStepSlam(SlamEngine(SlamConfig.for_lidar_360()))
    for scan, odom in _scans(12):
        runner.submit(ScanEvent(scan, odom, np.eye(3) * 1e-4))
    runner.finish()
    stamps, poses = runner.engine.trajectory()
    assert len(runner.results) == 12 and runner.dropped == 0
    assert np.allclose(stamps, 0.2 * np.arange(12))
    assert np.abs(poses[-1, 0] - 0.11) < 0.03


def test_threaded_runner_drops_the_oldest_scan_when_its_queue_is_full_and_counts_it():
    runner = ThreadedSlam(SlamEngine(SlamConfig.for_lidar_360()), queue_size=2)
    scans = _scans(30)
    for scan, odom in scans:  # far faster than the engine: the queue overflows
        runner.submit(ScanEvent(scan, odom, np.eye(3) * 1e-4))
    runner.finish()  # drains what is queued
    assert runner.dropped > 0
    assert len(runner.results) + runner.dropped == len(scans)
    assert runner.results[-1].stamp == scans[-1][0].stamp  # the newest scan is never the one dropped
    assert runner.latest is runner.results[-1]
