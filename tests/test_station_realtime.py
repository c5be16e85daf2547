"""What keeps the station's 50 Hz loop thread from waiting on the other threads of the process (the
web server, SLAM beside the loop): the SLAM kernels release the GIL, the start-up heap is out of
the garbage collector's reach (a full collection holds the GIL for all of it), and the GIL comes
back to the loop thread within 1 ms."""

from __future__ import annotations

import gc
import importlib
import pkgutil
import sys

import numba.core.registry

import slam


def slam_kernels():
    for info in pkgutil.iter_modules(slam.__path__):
        module = importlib.import_module(f"slam.{info.name}")
        for name, obj in vars(module).items():
            if isinstance(obj, numba.core.registry.CPUDispatcher) and obj.__module__ == module.__name__:
                yield f"slam.{info.name}.{name}", obj


def test_every_numba_kernel_of_the_slam_engine_releases_the_gil():
    """Without nogil a kernel holds the GIL for its whole call (occupancy_map's ray kernel 20-60 ms, a
    match 5-20 ms): the loop thread, back from its own GIL-free physics step, waits that long."""
    kernels = dict(slam_kernels())
    assert len(kernels) >= 10, sorted(kernels)  # the matcher, grids, ray casting, refinement, map
    holding = [name for name, k in kernels.items() if not k.targetoptions.get("nogil")]
    assert not holding, holding


def test_the_station_build_freezes_the_start_up_heap_and_shortens_the_gil_switch_interval(tmp_path):
    """After build() the collector tracks only what was made since: a full collection over the ~180 000
    start-up objects (numpy, scipy, MuJoCo, Starlette, ...) took ~0.1 s holding the GIL, five ticks.
    And a thread running Python hands the GIL back to the loop thread after 1 ms, not CPython's 5."""
    from spider.commands.station import build

    gc.unfreeze()
    interval = sys.getswitchinterval()
    try:
        session, station = build(out=tmp_path / "run")
        try:
            frozen, tracked = gc.get_freeze_count(), len(gc.get_objects())
            assert frozen > 50_000 and tracked < frozen / 5, (frozen, tracked)
            assert sys.getswitchinterval() <= 0.001
        finally:
            session.robot.close()
            session.stream.close()
    finally:
        gc.unfreeze()
        sys.setswitchinterval(interval)


def test_the_loop_thread_runs_at_real_time_priority_inside_the_block_and_as_before_after_it():
    """On a loaded machine the loop waits behind every runnable thread unless it asks for SCHED_FIFO
    (at load 15 on 2 cores: tick work p99 61 ms with three browsers; 2.6 ms under SCHED_FIFO)."""
    import os
    import threading

    from spider.station.warmup import realtime_priority

    seen: dict = {}

    def loop_thread() -> None:
        seen["before"] = os.sched_getscheduler(0)
        with realtime_priority() as got:
            seen["inside"], seen["got"] = os.sched_getscheduler(0), got
        seen["after"] = os.sched_getscheduler(0)

    t = threading.Thread(target=loop_thread)
    t.start()
    t.join()
    if seen["got"].startswith("SCHED_FIFO"):  # root, CAP_SYS_NICE or an rtprio limit (CI runs as root)
        assert seen["inside"] == os.SCHED_FIFO and seen["after"] == seen["before"] == os.SCHED_OTHER
    else:  # not permitted: the thread stays as it was and says why
        assert seen["inside"] == seen["before"] and seen["got"].startswith("normal (")
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # only that thread: this one never changed
