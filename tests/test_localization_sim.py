"""Localisation in the twin (issue 13): tracking on the map a mapping run saved, global localisation, kidnapping.

The twin walks the office world's built-in route (spider_eval/loc_harness.py drives SimRobot +
gait engine and feeds the runner ScanEvents as the loop does). Errors are against the sim's ground
truth at each scan's stamp.
"""

from __future__ import annotations

import numpy as np
import pytest

from localization import AmclConfig, load_map
from spider_eval.loc_harness import drive, make_twin, route_command
from slam import SlamConfig, SlamEngine
from slam.map_io import read_map, to_pixels, write_map
from spider.estimators.localization_runner import InStepLocalization
from spider.paths import WORLDS_DIR

MAPPING_S = 40.0  # the mapping run: the office route's first 40 s (corridor east, turning round)


class _Mapper:
    """The SLAM engine in the estimator slot (what spider run's in-step runner does)."""

    def __init__(self, spawn: np.ndarray) -> None:
        self.engine = SlamEngine(SlamConfig.for_lidar_360(), initial_pose=spawn)
        self.latest = None

    def submit(self, event) -> None:  # noqa: ANN001
        self.latest = self.engine.add_scan(event.scan, odom_pose=event.odom, odom_cov=event.odom_cov)


@pytest.fixture(scope="session")
def saved_map(tmp_path_factory):
    """A short mapping run in the office world, its map written as spider run writes it (map.yaml/pgm/png)."""
    robot, engine, spawn = make_twin("office", seed=0)
    mapper = _Mapper(spawn)
    drive(robot, engine, spawn, mapper, route_command("office_loop"), MAPPING_S)
    mapper.engine.finish()
    grid = mapper.engine.occupancy_map(0.05)
    path = write_map(tmp_path_factory.mktemp("mapping") / "map.yaml", grid)
    return path, grid


def _converged_at(stamps: np.ndarray, pos_err: np.ndarray, yaw_err: np.ndarray, t0: float,
                  tol_m: float = 0.2, tol_rad: float = np.deg2rad(5.0)) -> float:
    """First stamp after t0 from which the estimate stays within tolerance to the end; inf if never."""
    ok = (pos_err <= tol_m) & (yaw_err <= tol_rad)
    after = stamps >= t0
    bad = np.nonzero(after & ~ok)[0]
    if not ok[after][-1]:
        return np.inf
    start = bad[-1] + 1 if len(bad) else np.nonzero(after)[0][0]
    return float(stamps[start])


def test_the_saved_map_loads_back_exactly(saved_map):
    path, grid = saved_map
    back = read_map(path)
    assert back.resolution == grid.resolution and back.origin == grid.origin
    np.testing.assert_array_equal(to_pixels(back), to_pixels(grid))  # the trinary classes, cell for cell
    assert (back.data == 100).sum() > 500 and (back.data == 0).sum() > 5000  # a real map, not an empty one


def test_tracking_from_the_true_pose_on_the_saved_map_is_within_3_cm_and_1_deg(saved_map):
    path, _ = saved_map
    grid = load_map(path)
    robot, engine, spawn = make_twin("office", seed=1)  # another seed: other lidar noise than the mapping run
    runner = InStepLocalization(grid, AmclConfig(), initial_pose=spawn, seed=1)
    d = drive(robot, engine, spawn, runner, route_command("office_loop"), MAPPING_S)
    pos, yaw = d.errors()
    odom_pos = np.hypot(*(np.asarray(d.odom)[:, :2] - np.asarray(d.truth)[:, :2]).T)
    ate, yaw_rms = float(np.sqrt(np.mean(pos**2))), float(np.degrees(np.sqrt(np.mean(yaw**2))))
    assert len(pos) > 150
    assert ate <= 0.03, f"tracking ATE {ate:.4f} m"
    assert yaw_rms <= 1.0, f"yaw RMS {yaw_rms:.3f} deg"
    assert np.sqrt(np.mean(odom_pos**2)) > 3 * ate  # the map did the work, not the odometry


def test_global_localisation_from_a_uniform_spread_converges_within_30_s():
    grid = load_map(WORLDS_DIR / "office.yaml")  # the whole office: a map_server map made elsewhere
    robot, engine, spawn = make_twin("office", seed=2)
    runner = InStepLocalization(grid, AmclConfig(), initial_pose=None, seed=2)
    first = runner.amcl.pf.particles
    assert np.ptp(first[:, 0]) > 10 and np.ptp(first[:, 1]) > 7  # spread over the office, not near the spawn
    d = drive(robot, engine, spawn, runner, route_command("office_loop"), 40.0)
    stamps, _, _ = d.arrays()
    pos, yaw = d.errors()
    t_conv = _converged_at(stamps, pos, yaw, stamps[0])
    assert t_conv - stamps[0] <= 30.0, f"converged at {t_conv:.1f} s"
    assert pos[0] > 0.2 or yaw[0] > np.deg2rad(5)  or runner.results[0].n_clusters > 1  # it did not start converged


def test_a_kidnapped_twin_is_noticed_and_relocalised_within_30_s():
    grid = load_map(WORLDS_DIR / "office.yaml")
    robot, engine, spawn = make_twin("office", seed=3)
    runner = InStepLocalization(grid, AmclConfig(), initial_pose=spawn, seed=3)
    kidnap_s = 12.0

    def carry_away() -> None:
        x, y, yaw = robot.true_pose()
        robot.teleport(x + 5.0, y, yaw)

    d = drive(robot, engine, spawn, runner, route_command("office_loop"), kidnap_s + 35.0, events={kidnap_s: carry_away})
    stamps, _, _ = d.arrays()
    pos, yaw = d.errors()
    before = stamps < kidnap_s
    assert np.all(pos[before] < 0.1)  # tracking before
    after = np.nonzero(stamps > kidnap_s + 0.2)[0]  # scans taken wholly after the teleport
    assert pos[after[0]] > 4.0  # the twin was carried 5 m: the estimate is off
    fit_before = np.median([r.fit for r in runner.results[: int(before.sum())]])
    assert min(runner.results[k].fit for k in after[:10]) < 0.8 * fit_before  # the filter noticed: the scan fits worse
    t_rec = _converged_at(stamps, pos, yaw, kidnap_s)
    assert t_rec - kidnap_s <= 30.0, f"recovered {t_rec - kidnap_s:.1f} s after the kidnapping"
    assert runner.amcl.pf.injected > 0  # recovered by random-particle injection
