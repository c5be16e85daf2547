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
    from spider.cli.station import build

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


def test_the_loop_thread_runs_above_the_others_and_the_process_above_normal_threads_inside_the_block():
    """On a loaded machine the loop waits behind every runnable thread unless it asks for SCHED_FIFO
    (at load 15 on 2 cores: tick work p99 61 ms with three browsers; 2.6 ms under SCHED_FIFO), and the
    threads it shares the GIL with must not wait behind other processes while they hold it."""
    import os
    import subprocess
    import threading
    import time

    from spider.session.realtime import realtime_priority

    seen: dict = {}
    other_started, other_stop = threading.Event(), threading.Event()

    spawn = threading.Event()

    def other() -> None:  # a thread of the process started before (the web server, SLAM, a test's browser driver)
        seen["other_tid"] = threading.get_native_id()
        other_started.set()
        spawn.wait(10)  # inside the block: a child process started from a raised thread
        seen["grandchild"] = int(subprocess.run([sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
                                                capture_output=True, text=True, check=True).stdout)
        other_stop.wait(10)

    def loop_thread() -> None:
        seen["before"] = os.sched_getscheduler(0)
        with realtime_priority() as got:
            seen["got"] = got
            seen["inside"] = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
            tid = seen["other_tid"]
            seen["other_inside"] = os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority
            child = threading.Thread(target=lambda: seen.setdefault("child", os.sched_getscheduler(0)))
            child.start()
            child.join()
            spawn.set()
            while "grandchild" not in seen:
                time.sleep(0.01)
        seen["after"] = os.sched_getscheduler(0)
        seen["other_after"] = os.sched_getscheduler(seen["other_tid"])

    t_other = threading.Thread(target=other)
    t_other.start()
    other_started.wait(5)
    t = threading.Thread(target=loop_thread)
    t.start()
    t.join()
    other_stop.set()
    t_other.join()
    if seen["got"].startswith("SCHED_FIFO"):  # root, CAP_SYS_NICE or an rtprio limit (CI runs as root)
        fifo = os.SCHED_FIFO
        assert seen["inside"][0] & ~os.SCHED_RESET_ON_FORK == seen["other_inside"][0] & ~os.SCHED_RESET_ON_FORK == fifo
        assert seen["inside"][1] > seen["other_inside"][1] >= 1  # the loop above the threads it shares the GIL with
        assert seen["child"] == os.SCHED_OTHER  # what the loop thread starts does not inherit its priority
        assert seen["grandchild"] == os.SCHED_OTHER  # nor a process started from another raised thread (a browser)
        assert seen["after"] == seen["before"] == seen["other_after"] == os.SCHED_OTHER
    else:  # not permitted: nothing changes and it says why
        assert seen["inside"][0] == seen["before"] and seen["got"].startswith("normal (")


def test_spider_run_realtime_takes_the_same_measures_and_gives_the_priority_back(tmp_path):
    """`spider run --realtime` paces the twin by the wall clock as the station does: its loop thread gets
    the same real-time priority (recorded in config.json) and, once the run ends, normal priority again;
    the process's heap is frozen and the GIL switch interval is 1 ms while it runs."""
    import json
    import os

    from spider.cli.main import main

    gc.unfreeze()
    interval = sys.getswitchinterval()
    try:
        out = tmp_path / "rt"
        assert main(["run", "--realtime", "--duration", "3", "--out", str(out), "--quiet"]) == 0
        config = json.loads((out / "config.json").read_text())
        got = config["loop_thread"]
        assert got.startswith("SCHED_FIFO") or got.startswith("normal ("), got
        assert os.sched_getscheduler(0) == os.SCHED_OTHER  # given back after the loop
        assert gc.get_freeze_count() > 50_000 and sys.getswitchinterval() <= 0.001
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["ticks"] >= 100, metrics["ticks"]  # 3 s at 50 Hz, in real time
    finally:
        gc.unfreeze()
        sys.setswitchinterval(interval)
