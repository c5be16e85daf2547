"""Global SLAM on a worker thread gives the in-step trajectory, graph and closures, and passes on its errors."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from slam import SlamConfig, SlamEngine
from slam.logs import load_scans

INTEL = Path(__file__).resolve().parents[1] / "data" / "datasets" / "intel.log.gz"


def run(scans: list, start: np.ndarray, global_thread: bool, search_threads: int) -> SlamEngine:
    cfg = SlamConfig.for_carmen()
    engine = SlamEngine(cfg.with_changes(loop_closure=replace(cfg.loop_closure, search_threads=search_threads)),
                        initial_pose=start, global_thread=global_thread)
    for scan in scans:
        engine.add_scan(scan, odom_pose=scan.odom_pose)
    engine.finish()
    return engine


def test_the_worker_thread_and_parallel_searches_give_exactly_the_one_thread_trajectory() -> None:
    _, scans, start = load_scans(INTEL, 1500)  # the first ~5 min: the first loops of the building
    step = run(scans, start, global_thread=False, search_threads=1)  # everything in this thread, in step
    threaded = run(scans, start, global_thread=True, search_threads=2)
    assert step.loop_closures >= 5 and step.glob.optimizations >= 2  # a run with loop closures and optimisations
    assert step.glob.wide_searches > 0  # ... and the wide tier's searches
    assert threaded.loop_closures == step.loop_closures
    assert threaded.glob.optimizations == step.glob.optimizations
    assert threaded.glob.wide_candidates == step.glob.wide_candidates
    assert threaded.glob.search.searches == step.glob.search.searches
    s_stamps, s_poses = step.trajectory()
    t_stamps, t_poses = threaded.trajectory()
    np.testing.assert_array_equal(t_stamps, s_stamps)
    np.testing.assert_array_equal(t_poses, s_poses)  # bit for bit: the same sequence of operations


def test_an_error_on_the_worker_is_raised_in_the_callers_thread() -> None:
    kind, scans, start = load_scans(INTEL, 40)
    engine = SlamEngine(SlamConfig.for_carmen(), initial_pose=start, global_thread=True)

    def broken(*_args: object) -> int:
        raise ValueError("graph exploded")

    engine.glob.add = broken  # a fault inside global SLAM (not a mock of the code under test: the worker is)
    with pytest.raises(RuntimeError, match="worker thread") as info:
        for scan in scans:
            engine.add_scan(scan, odom_pose=scan.odom_pose)
        engine.finish()
    assert isinstance(info.value.__cause__, ValueError)
