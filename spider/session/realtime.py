"""Before a wall-clock loop starts: compile (or load) the scan matcher, take the start-up heap out of the GC's view,
hand the GIL over sooner, and run the loop's thread at real-time priority.

Every command whose loop follows the wall clock uses these: `spider station`, `spider run --realtime`
(and any run on a real or linked robot) and `spider serve` on the robot's computer.
"""

from __future__ import annotations

import contextlib
import gc
import os
import sys
import threading
from typing import Iterator

import numpy as np

from slam import SlamConfig, SlamEngine
from slam.pose_graph import PoseGraph
from spider.session.outputs import MAP_RESOLUTION_M


def warm_up_slam() -> None:
    """Compile (or load from numba's cache) the scan matcher before the loop starts: a first compile
    takes tens of seconds, and a real-time loop must not spend them with scans piling up."""
    from spider.robot.hal import LidarScan

    a = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    r = 2.0 / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a)))  # a 4 m square room
    engine = SlamEngine(SlamConfig.for_lidar_360(), initial_pose=np.zeros(3))
    for k in range(3):
        engine.add_scan(LidarScan(0.2 * k, a, r, np.zeros(360), np.full(360, 40, np.uint8)), odom_pose=np.zeros(3), odom_cov=np.eye(3) * 1e-4)
    engine.occupancy_map(MAP_RESOLUTION_M)
    engine.debug()
    graph = PoseGraph()  # the pose graph's kernels (assembly, block LDL^T): a first optimisation would compile them
    for x in (0.0, 1.0, 2.0):
        graph.add_node(np.array([x, 0.0, 0.0]))
    graph.add_edge(0, 1, np.array([1.0, 0.0, 0.0]), np.eye(3))
    graph.add_edge(1, 2, np.array([1.0, 0.0, 0.0]), np.eye(3))
    graph.add_edge(0, 2, np.array([2.1, 0.0, 0.0]), np.eye(3))
    graph.optimize(2)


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


GIL_SWITCH_INTERVAL_S = 0.001  # CPython's default is 0.005


def shorten_gil_switch_interval(interval_s: float = GIL_SWITCH_INTERVAL_S) -> float:
    """Ask a thread running Python to hand the GIL over after ``interval_s`` instead of 5 ms; returns the old value.

    Why: the loop thread gives the GIL up several times a tick (the physics step and the pacing
    sleep release it) and must get it back from whichever thread runs Python meanwhile (the web
    server encoding frames, SLAM's Python between its kernels). Each time it waits up to the switch
    interval: at 5 ms, two or three waits in one tick are half of the 20 ms period. Threads that
    compute for long switch a little more often, at a few microseconds a switch.
    """
    old = sys.getswitchinterval()
    sys.setswitchinterval(interval_s)
    return old


LOOP_PRIORITY = 10  # SCHED_FIFO priority of the loop's thread, 1-99 (ros2_control's controller manager asks for 50)
SHARER_PRIORITY = 1  # SCHED_FIFO priority of the process's other threads: above every normal thread, below the loop


def _threads() -> list[int]:
    """Native ids of this process's threads (Linux)."""
    return [int(t) for t in os.listdir("/proc/self/task")]


@contextlib.contextmanager
def realtime_priority(loop_priority: int = LOOP_PRIORITY, sharer_priority: int = SHARER_PRIORITY) -> Iterator[str]:
    """Inside the block: the calling thread (the loop's) under SCHED_FIFO at ``loop_priority``, the
    process's other threads under SCHED_FIFO at ``sharer_priority``; as they were after it.

    Why: on a loaded machine the 50 Hz loop otherwise waits its turn behind every runnable thread of
    every process (2 cores at load 15: tick work p99 61 ms with three browsers); a real-time control
    loop asks for a real-time policy, as ros2_control's does. The other threads too, one step below:
    they share the GIL with the loop, and one preempted by an unrelated process while it holds the
    GIL stalls the loop however high the loop's own priority (with only the loop raised, at load 18:
    late wake-ups of 40-150 ms; with the whole process raised: none in 30 s). Nothing started from
    a raised thread inherits the policy (SCHED_RESET_ON_FORK): not a thread started later, and above
    all not a child process (a browser started from the raised main thread of a test once ran its
    renderers at real-time priority and starved the machine). The loop sleeps most of each tick and
    SLAM / the web server use a fraction of a core; Linux's RT throttling (sched_rt_runtime_us)
    caps a runaway. Needs CAP_SYS_NICE or an rtprio limit (root
    has it; a user: `ulimit -r` / limits.conf); without it nothing changes. Yields what the loop's
    thread got, for the run's config; writing the outputs after the block runs at normal priority.
    """
    me = threading.get_native_id()
    changed: dict[int, tuple[int, os.sched_param]] = {}
    try:
        changed[me] = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(loop_priority))
    except (OSError, AttributeError) as exc:  # not permitted, or no SCHED_FIFO on this system
        yield f"normal ({getattr(exc, 'strerror', None) or exc})"
        return
    for tid in _threads():
        if tid != me:
            try:
                old = os.sched_getscheduler(tid), os.sched_getparam(tid)
                os.sched_setscheduler(tid, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(sharer_priority))
                changed[tid] = old
            except OSError:  # the thread ended meanwhile
                pass
    try:
        yield f"SCHED_FIFO {loop_priority} (other threads {sharer_priority})"
    finally:
        for tid, (policy, param) in changed.items():
            try:
                os.sched_setscheduler(0 if tid == me else tid, policy, param)
            except OSError:
                pass


def prepare_wall_clock_process() -> None:
    """The two process-wide measures, called once after start-up and before the loop: freeze the heap
    built so far, shorten the GIL switch interval (each function says why)."""
    freeze_start_up_heap()
    shorten_gil_switch_interval()
