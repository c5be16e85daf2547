"""Compile (or load from numba's cache) the scan matcher before a wall-clock loop starts."""

from __future__ import annotations

import numpy as np

from slam import SlamConfig, SlamEngine
from spider.outputs import MAP_RESOLUTION_M


def warm_up_slam() -> None:
    """Compile (or load from numba's cache) the scan matcher before the loop starts: a first compile
    takes tens of seconds, and a real-time loop must not spend them with scans piling up."""
    from spider.hal import LidarScan

    a = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    r = 2.0 / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a)))  # a 4 m square room
    engine = SlamEngine(SlamConfig.for_lidar_360(), initial_pose=np.zeros(3))
    for k in range(3):
        engine.add_scan(LidarScan(0.2 * k, a, r, np.zeros(360), np.full(360, 40, np.uint8)), odom_pose=np.zeros(3), odom_cov=np.eye(3) * 1e-4)
    engine.occupancy_map(MAP_RESOLUTION_M)
    engine.debug()
