"""Before a wall-clock loop starts: compile (or load) the scan matcher, and take the start-up heap out of the GC's view."""

from __future__ import annotations

import gc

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


def freeze_start_up_heap() -> int:
    """Collect once, then move every object alive now to the GC's permanent generation (``gc.freeze``).

    Why: after start-up the process holds ~180 000 container objects (numpy, scipy, MuJoCo,
    numba, Starlette, ...) that live as long as the process. A full (generation 2) collection
    walks all of them holding the GIL, ~0.1 s on this machine: whatever thread triggers it, the
    loop thread waits five ticks. Frozen, they are never walked again; later full collections see
    only what the run itself made. Returns the number of objects frozen.
    """
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()
