"""The localisation runner in the loop's estimator slot (spider/estimators/localization_runner.py), on synthetic scans."""

from __future__ import annotations

import numpy as np
import pytest

from gait.commands import Walk
from spider.runtime.vocabulary import GlobalLocalize, SetPose
from localization import AmclConfig
import se2
from slam.map_io import GridMap
from slam_synthetic import RES, make_world, simulate
from spider.estimators.localization_runner import InStepLocalization, ThreadedLocalization, make_localization_runner
from spider.runtime.stream import ScanEvent


@pytest.fixture(scope="module")
def world():
    occ, _ = make_world()
    grid = GridMap(np.where(occ, 100, 0).astype(np.int8), RES, (0.0, 0.0, 0.0))
    scans, truth = simulate(12.0, np.random.default_rng(0), sweep=False)
    return grid, [ScanEvent(s, t, np.eye(3) * 1e-4, t) for s, t in zip(scans, truth)], truth


def test_in_step_runner_tracks_and_serves_the_loaded_map_and_the_particle_cloud(world):
    grid, events, truth = world
    runner = make_localization_runner(grid, threaded=False, initial_pose=truth[0], seed=0)
    assert isinstance(runner, InStepLocalization) and runner.loop_closures == 0 and runner.latest is None
    for ev in events:
        runner.submit(ev)
    stamps, poses = runner.trajectory()
    assert len(stamps) == len(events) and runner.latest.stamp == stamps[-1]
    d = se2.relative(truth, poses)
    assert np.max(np.hypot(d[:, 0], d[:, 1])) < 0.08  # (the synthetic raster's walls sit on cell edges: a few cm of bias)
    runner.request_map(0.05)
    assert runner.latest_map is grid
    view = runner.extra()
    assert view.particles.shape[1] == 3 and view.particles.shape[0] == len(view.weights) >= 500
    np.testing.assert_allclose(view.weights.sum(), 1.0)
    view.particles[:] = 0.0  # a copy: the observer cannot disturb the filter
    assert np.all(runner.amcl.pf.particles[:, 0] > 1.0)
    assert runner.debug() == {} and runner.dropped == 0


def test_set_pose_and_global_localize_reinitialise_the_filter(world):
    grid, events, truth = world
    runner = InStepLocalization(grid, AmclConfig(), initial_pose=truth[0], seed=1)
    assert runner.handle(SetPose(8.0, 9.0, 1.0))
    p = runner.amcl.pf.particles
    np.testing.assert_allclose(p[:, :2].mean(axis=0), [8.0, 9.0], atol=0.05)
    assert runner.handle(GlobalLocalize())
    p = runner.amcl.pf.particles
    assert len(p) == AmclConfig().global_particles and np.ptp(p[:, 0]) > 14 and np.ptp(p[:, 1]) > 10
    assert not runner.handle(Walk(0.1, 0.0, 0.0))
    with pytest.raises(ValueError, match="not on a free cell"):
        runner.handle(SetPose(100.0, 0.0, 0.0))


def test_threaded_runner_drops_the_oldest_scans_when_full_and_keeps_commands(world):
    grid, events, truth = world
    runner = ThreadedLocalization(grid, AmclConfig(), initial_pose=truth[0], seed=2, queue_size=2)
    for ev in events[:40]:
        runner.submit(ev)
    runner.handle(SetPose(*truth[40]))
    for ev in events[40:]:
        runner.submit(ev)
    runner.finish()
    assert runner.dropped > 0 and len(runner.results) + runner.dropped == len(events)
    d = se2.relative(truth[-1], runner.latest.pose)
    assert np.hypot(d[0], d[1]) < 0.1  # the SetPose was applied in order, the latest scans processed


def test_a_failing_worker_surfaces_in_the_loop_thread(world):
    grid, events, truth = world
    runner = ThreadedLocalization(grid, AmclConfig(), initial_pose=truth[0], seed=3)
    runner.submit(ScanEvent(scan=None, odom=truth[0], odom_cov=np.eye(3)))  # no scan in it: the worker fails
    with pytest.raises(RuntimeError, match="localisation worker failed"):
        runner.finish()


def test_the_run_options_localizer_checks_map_and_pose_before_anything_runs(tmp_path):
    from slam.map_io import write_map
    from spider.errors import ConfigError
    from spider.estimators.localization_runner import localizer_from_options

    data = np.zeros((40, 40), dtype=np.int8)
    data[[0, -1], :] = data[:, [0, -1]] = 100
    path = write_map(tmp_path / "m.yaml", GridMap(data, 0.05, (0.0, 0.0, 0.0)))
    runner = localizer_from_options(path, np.array([1.0, 1.0, 0.0]), False, threaded=False)
    assert isinstance(runner, InStepLocalization)
    runner = localizer_from_options(path, None, True, threaded=True)
    assert isinstance(runner, ThreadedLocalization) and len(runner.amcl.pf.particles) == AmclConfig().global_particles
    runner.finish()
    with pytest.raises(ConfigError, match=r"m\.yaml: initial pose \(5\.000, 1\.000\) is not on a free cell"):
        localizer_from_options(path, np.array([5.0, 1.0, 0.0]), False, threaded=False)
    with pytest.raises(ConfigError, match=r"nope\.yaml"):
        localizer_from_options(tmp_path / "nope.yaml", None, True, threaded=False)
