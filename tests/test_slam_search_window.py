"""The front end's search window follows the uncertainty of the motion since the previous scan (issue 10, bug 2).

Before, the engine sized the window from the cumulative dead-reckoning covariance the loop passed:
after ~25 m of walking every scan was searched over 3x the window. Now add_scan takes the covariance
of the increment (se2.increment_cov turns a filter's cumulative covariances into it).
"""

import numpy as np
from pytest import approx

import se2
from gait.odometry import GaitOdometry
from slam import SlamConfig, SlamEngine
from slam.engine import window_scales
from slam_synthetic import loop_path, simulate

RATE_HZ = 2.0
TICKS_PER_SCAN = 10


def odometry_at_scans(stamps: np.ndarray, odo: GaitOdometry) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Integrate the true path's twist tick by tick; (pose, cumulative cov) at each scan stamp."""
    poses, covs = [odo.pose.copy()], [odo.cov.copy()]
    dt = 1.0 / RATE_HZ / TICKS_PER_SCAN
    for t0 in stamps[:-1]:
        path = loop_path(t0 + dt * np.arange(TICKS_PER_SCAN + 1), 1.0)
        for a, b in zip(path[:-1], path[1:]):
            odo.integrate(se2.log(se2.relative(a, b)) / dt, dt)
        poses.append(odo.pose.copy())
        covs.append(odo.cov.copy())
    return poses, covs


def test_increment_cov_is_what_a_fresh_filter_accumulates_over_the_same_motion():
    stamps = np.arange(30) / RATE_HZ
    odo = GaitOdometry(pose=loop_path(np.zeros(1), 1.0)[0])
    poses, covs = odometry_at_scans(stamps, odo)
    fresh = GaitOdometry(pose=poses[12].copy())  # zero covariance at scan 12
    poses2, covs2 = odometry_at_scans(stamps[12:], fresh)
    np.testing.assert_allclose(poses2[-1], poses[-1], atol=1e-12)
    np.testing.assert_allclose(se2.increment_cov(poses[12], covs[12], poses[-1], covs[-1]), covs2[-1], atol=1e-12)


def test_the_search_window_stays_the_same_size_over_a_fifty_metre_walk():
    scans, truth = simulate(53.0, np.random.default_rng(1), rate_hz=RATE_HZ, beams=180, speed_mps=1.0)
    stamps = np.array([s.stamp for s in scans])
    odo = GaitOdometry(sigma_xy_per_sqrt_m=0.1, pose=truth[0].copy())  # 0.5 m per scan: 3 sigma = 0.85 windows
    poses, covs = odometry_at_scans(stamps, odo)
    cfg = SlamConfig.for_lidar_360()
    engine = SlamEngine(cfg, initial_pose=truth[0])
    scale, walked = [], [0.0]
    for k, scan in enumerate(scans):
        inc = se2.increment_cov(poses[k - 1], covs[k - 1], poses[k], covs[k]) if k else np.zeros((3, 3))
        engine.add_scan(scan, poses[k], inc)
        scale.append(engine.window_scale)
        walked.append(walked[-1] + float(np.hypot(*(truth[k, :2] - truth[k - 1, :2]))) if k else 0.0)
    scale, walked = np.array(scale), np.array(walked[1:])
    assert walked[-1] > 50.0
    moving = walked > 3.0  # past the start-up ramp: constant speed
    lin = scale[moving, 0]
    assert 0.6 < lin[0] < 1.0  # inside the clip range: the window really follows the increment's sigma
    assert lin.max() < 1.05 * lin[0]  # the same at 50 m as at 3 m (turns add a little lever arm)
    first_lap = moving & (walked < 32.0)
    assert scale[moving].max(axis=0) == approx(scale[first_lap].max(axis=0))  # the second lap needs no more
    # what the window was before: sized from the covariance accumulated since the start
    grown = window_scales(cfg.front_end, se2.rotate_cov(covs[-1], 0.0))
    assert grown[0] == cfg.front_end.max_window_scale and grown[0] > 3 * lin[0]
