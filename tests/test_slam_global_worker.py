"""Global SLAM on a worker thread gives the in-step trajectory, graph and closures, and passes on its errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slam import SlamConfig, SlamEngine
from spider.commands.slam import load_scans, run_engine

INTEL = Path(__file__).resolve().parents[1] / "data" / "datasets" / "intel.log.gz"


def test_the_worker_thread_gives_exactly_the_in_step_trajectory_and_loop_closures() -> None:
    kind, scans, start = load_scans(INTEL, 1500)  # the first ~5 min: the first loops of the building
    step, _ = run_engine(kind, scans, start, progress=False, global_thread=False)
    threaded, _ = run_engine(kind, scans, start, progress=False, global_thread=True)
    assert step.loop_closures >= 5 and step.glob.optimizations >= 2  # a run with loop closures and optimisations, not a chain
    assert threaded.loop_closures == step.loop_closures
    assert threaded.glob.optimizations == step.glob.optimizations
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
