"""The refined pose fused over scans: the Kalman step, the local-window scan match, and what they buy on a coarse map."""

from __future__ import annotations

import numpy as np
import pytest

from localization import Amcl, AmclConfig
from localization.local_window import LocalWindow
from localization.pose_fusion import OdometryNoise, correct, predict
import se2
from slam.map_io import GridMap
from slam.preprocess import scan_to_points
from slam_synthetic import make_world, simulate


def test_the_kalman_step_weighs_prediction_and_match_by_their_information():
    pred, cov = np.array([1.0, 2.0, 0.1]), np.diag([1e-4, 1e-4, 1e-4])
    match = np.array([1.02, 1.98, 0.12])
    out, post = correct(pred, cov, match, np.linalg.inv(cov))  # equally sure: half way, half the variance
    np.testing.assert_allclose(out, [1.01, 1.99, 0.11], atol=1e-12)
    np.testing.assert_allclose(post, cov / 2, atol=1e-15)
    corridor = np.diag([0.0, 1e8, 1e8])  # the match says nothing along x (a corridor's axis): x stays predicted
    out, _ = correct(pred, cov, match, corridor)
    assert out[0] == pytest.approx(1.0, abs=1e-9) and out[1] == pytest.approx(1.98, abs=1e-5)
    out, _ = correct(np.array([0.0, 0.0, np.pi - 0.01]), cov, np.array([0.0, 0.0, -np.pi + 0.01]), np.linalg.inv(cov))
    assert abs(se2.wrap1(out[2] - np.pi)) < 1e-9  # across the yaw seam: the short way round
    moved, grown = predict(pred, cov, np.array([0.5, 0.0, 0.2]), OdometryNoise())
    np.testing.assert_allclose(moved, se2.compose(pred, np.array([0.5, 0.0, 0.2])))
    j = np.array([[1.0, 0.0, -(moved[1] - pred[1])], [0.0, 1.0, moved[0] - pred[0]], [0.0, 0.0, 1.0]])
    assert np.all(np.linalg.eigvalsh(grown - j @ cov @ j.T) > 0)  # beyond the carried-over uncertainty, moving adds some in every direction


def test_the_local_window_recovers_the_motion_from_an_offset_guess():
    scans, truth = simulate(6.0, np.random.default_rng(1), sweep=False)
    window = LocalWindow(5)
    for k in range(5, 10):
        window.add(scan_to_points(scans[k].angles, scans[k].ranges), truth[k])
    k = 11
    pose, info = window.match(scan_to_points(scans[k].angles, scans[k].ranges), se2.compose(truth[k], np.array([0.04, -0.03, 0.02])))
    d = se2.relative(truth[k], pose)
    assert np.hypot(d[0], d[1]) < 0.01 and abs(d[2]) < np.deg2rad(0.3)
    assert np.all(np.linalg.eigvalsh(info) > 0)  # a room pins down every direction


def _coarse_map(cell_m: float) -> GridMap:
    """The synthetic world on a coarser raster (a cell is occupied if any fine cell in it is): walls off by up to a cell."""
    occ, _ = make_world()
    f = int(round(cell_m / 0.05))
    h, w = occ.shape[0] // f * f, occ.shape[1] // f * f
    coarse = occ[:h, :w].reshape(h // f, f, w // f, f).any(axis=(1, 3))
    return GridMap(np.where(coarse, 100, 0).astype(np.int8), cell_m, (0.0, 0.0, 0.0))


def test_fusing_over_scans_tracks_the_motion_better_than_matching_each_scan_to_a_coarse_map():
    rng = np.random.default_rng(2)
    scans, truth = simulate(25.0, rng, sweep=False)
    odom = [truth[0]]
    for k in range(1, len(truth)):  # wheel-grade odometry: 2 % scale error and noise
        d = se2.relative(truth[k - 1], truth[k])
        odom.append(se2.compose(odom[-1], d * (1 + rng.normal(0, 0.02, 3)) + rng.normal(0, [0.002, 0.002, 0.002])))
    grid = _coarse_map(0.15)
    errors = {}
    for fuse in (False, True):
        amcl = Amcl(grid, AmclConfig(refine=True, refine_method="icp", refine_fuse=fuse), seed=2)
        amcl.set_pose(truth[0])
        est = np.array([amcl.add_scan(s.stamp, scan_to_points(s.angles, s.ranges), o).pose for s, o in zip(scans, odom)])
        # relative motion over 1 s (5 scans) against the truth's, as the relations metric measures it
        rel = se2.relative(se2.relative(est[:-5], est[5:]), se2.relative(truth[:-5], truth[5:]))
        errors[fuse] = float(np.mean(np.hypot(rel[:, 0], rel[:, 1])))
        d = se2.relative(truth, est)
        assert np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2)) < 0.08  # on the map either way
    assert errors[True] < 0.8 * errors[False]  # measured 2.0 mm against 3.1 mm
