"""Tests of the pure localisation library (localization/): each model on its own, then the whole filter on synthetic scans."""

from __future__ import annotations

import math

import numpy as np
import pytest

from localization import (Amcl, AmclConfig, FreeSpace, LikelihoodField, OmniMotionModel, ParticleFilter, clusters,
                          effective_sample_size, kld_bound, kld_count, low_variance_indices, subsample_beams)
import se2
from slam.map_io import GridMap
from slam.preprocess import scan_to_points
from slam_synthetic import RES, make_world, simulate


def _box_map() -> GridMap:
    """A 4 m x 3 m room: walls one cell thick, free inside, unknown outside the walls' ring."""
    data = np.full((64, 84), -1, dtype=np.int8)
    data[2:62, 2:82] = 100
    data[3:61, 3:81] = 0
    return GridMap(data, 0.05, (-0.1, -0.1, 0.0))


def test_omni_motion_model_mean_is_the_odometry_increment_and_noise_follows_the_alphas():
    rng = np.random.default_rng(0)
    model = OmniMotionModel(alpha1=0.1, alpha2=0.05, alpha3=0.2, alpha4=0.3, alpha5=0.15)
    start = np.tile([1.0, 2.0, 0.5], (20000, 1))
    old, new = np.array([0.0, 0.0, 0.0]), np.array([0.3, 0.4, 0.2])  # 0.5 m at bearing 53 deg, 0.2 rad
    moved = model.move(start, old, new, rng)
    expect = se2.compose(start[0], se2.relative(old, new))
    np.testing.assert_allclose(moved.mean(axis=0), expect, atol=0.01)
    # spreads along / across the motion and in yaw: Nav2's formulas
    d = moved[:, :2] - expect[:2]
    b = math.atan2(0.4, 0.3) + 0.5
    along, across = d @ [math.cos(b), math.sin(b)], d @ [math.sin(b), -math.cos(b)]
    assert np.std(along) == pytest.approx(math.sqrt(0.2 * 0.25 + 0.1 * 0.04), rel=0.05)
    assert np.std(across) == pytest.approx(math.sqrt(0.1 * 0.04 + 0.15 * 0.25), rel=0.05)
    assert np.std(moved[:, 2]) == pytest.approx(math.sqrt(0.3 * 0.04 + 0.05 * 0.25), rel=0.05)
    # no motion: no noise
    np.testing.assert_array_equal(model.move(start[:5], old, old, rng), start[:5])


def test_likelihood_field_scores_points_on_walls_best_and_points_off_the_map_as_the_clip():
    grid = _box_map()
    field = LikelihoodField(grid, sigma_hit=0.1, laser_likelihood_max_dist=1.0, laser_max_range=12.0)
    pose = np.array([[2.0, 1.5, 0.0]])
    on_wall = np.array([[-1.975, 0.0], [1.975, 0.0], [0.0, 1.475]])  # robot frame: the west, east, north walls
    off = on_wall + [0.0, -0.3]
    assert field.log_likelihood(pose, on_wall)[0] > field.log_likelihood(pose, on_wall * 0.9)[0]
    np.testing.assert_allclose(field.log_likelihood(pose, on_wall[:1]), field.best, atol=1e-9)
    assert field.log_likelihood(pose, np.array([[50.0, 0.0]]))[0] == pytest.approx(field.outside)
    assert field.log_likelihood(pose, off[:1])[0] == pytest.approx(field.best, abs=1e-9)  # still on the west wall
    assert field.distance_at(np.array([[2.0, 1.5]]))[0] == pytest.approx(1.0)  # clipped at max_dist
    assert len(subsample_beams(np.zeros((360, 2)), 60)) == 60 and len(subsample_beams(np.zeros((7, 2)), 60)) == 7


def test_kld_bound_grows_with_the_bins_and_the_count_stays_within_min_and_max():
    b = kld_bound(np.array([2, 10, 100, 1000]), 0.05, 0.99)
    assert np.all(np.diff(b) > 0) and b[-1] > 9000
    rng = np.random.default_rng(1)
    tight = np.tile([1.0, 1.0, 0.0], (5000, 1)) + rng.normal(0, 0.01, (5000, 3))
    wide = np.column_stack([rng.uniform(0, 20, 5000), rng.uniform(0, 20, 5000), rng.uniform(-3, 3, 5000)])
    assert kld_count(tight, 0.5, np.deg2rad(10), 0.05, 0.99, 500, 5000) == 500
    assert kld_count(wide, 0.5, np.deg2rad(10), 0.05, 0.99, 500, 5000) == 5000
    medium = np.tile([5.0, 5.0, 0.0], (5000, 1)) + rng.normal(0, [0.4, 0.4, 0.2], (5000, 3))
    assert 500 < kld_count(medium, 0.5, np.deg2rad(10), 0.05, 0.99, 500, 5000) < 5000


def test_low_variance_resampling_draws_in_proportion_and_keeps_equal_weights_intact():
    rng = np.random.default_rng(2)
    w = np.array([0.5, 0.25, 0.125, 0.125])
    idx = low_variance_indices(w, 8000, rng)
    np.testing.assert_array_equal(np.bincount(idx, minlength=4), [4000, 2000, 1000, 1000])
    np.testing.assert_array_equal(low_variance_indices(np.full(10, 0.1), 10, rng), np.arange(10))
    assert effective_sample_size(np.full(100, 0.01)) == pytest.approx(100)
    assert effective_sample_size(np.eye(1, 100)[0]) == pytest.approx(1)


def test_clusters_separate_hypotheses_heaviest_first_and_join_across_the_yaw_seam():
    rng = np.random.default_rng(3)
    a = np.column_stack([rng.normal(1, 0.05, 300), rng.normal(1, 0.05, 300), rng.normal(np.pi - 0.01, 0.02, 300)])
    a[:, 2] = se2.wrap(a[:, 2])  # straddles +-pi
    b = np.column_stack([rng.normal(6, 0.05, 100), rng.normal(3, 0.05, 100), rng.normal(0.5, 0.02, 100)])
    cl = clusters(np.vstack([a, b]), np.full(400, 1 / 400))
    assert len(cl) == 2 and cl[0].count == 300 and cl[0].weight == pytest.approx(0.75)
    np.testing.assert_allclose(cl[0].mean[:2], [1, 1], atol=0.02)
    assert abs(se2.wrap(cl[0].mean[2] - (np.pi - 0.01))) < 0.01
    assert cl[0].cov[2, 2] == pytest.approx(0.02**2, rel=0.3)  # circular: no 2 pi jump inside
    np.testing.assert_allclose(cl[1].mean, [6, 3, 0.5], atol=0.02)


def test_injection_starts_when_the_fit_drops_and_not_before():
    grid = _box_map()
    pf = ParticleFilter(FreeSpace(grid), np.random.default_rng(4), 100, 1000)
    pf.init_gaussian(np.array([2.0, 1.5, 0.0]), np.diag([1e-4, 1e-4, 1e-4]), 1000)
    for _ in range(30):
        pf.weigh(np.full(len(pf.particles), -0.6 * 60), 60, -0.6)  # every beam on a wall
        assert pf.injection_probability == 0.0
    for _ in range(10):
        pf.weigh(np.full(len(pf.particles), -2.0 * 60), 60, -0.6)  # the scan stopped fitting
    assert pf.injection_probability > 0.3
    pf.maybe_resample()
    assert pf.injected > 0.3 * len(pf.particles) * 0.5
    spread = pf.particles[np.hypot(pf.particles[:, 0] - 2, pf.particles[:, 1] - 1.5) > 0.3]
    assert len(spread) == pytest.approx(pf.injected, rel=0.2)  # the injected ones are spread over the room


def _synthetic(duration_s: float, seed: int):
    occ, _ = make_world()
    grid = GridMap(np.where(occ, 100, 0).astype(np.int8), RES, (0.0, 0.0, 0.0))
    rng = np.random.default_rng(seed)
    scans, truth = simulate(duration_s, rng, sweep=False)
    odom = [truth[0]]
    for k in range(1, len(truth)):  # odometry: 5 % scale error, noise and a heading drift per step
        d = se2.relative(truth[k - 1], truth[k])
        odom.append(se2.compose(odom[-1], d * (1 + rng.normal(0, 0.05, 3)) + rng.normal([0, 0, 0.002], [0.002, 0.002, 0.003])))
    return grid, scans, truth, np.array(odom)


def test_tracking_on_synthetic_scans_beats_the_odometry_by_far():
    grid, scans, truth, odom = _synthetic(40.0, 5)
    amcl = Amcl(grid, AmclConfig(), seed=5)
    amcl.set_pose(truth[0])
    est = np.array([amcl.add_scan(s.stamp, scan_to_points(s.angles, s.ranges), o).pose for s, o in zip(scans, odom)])
    d = se2.relative(truth, est)
    ate = np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2))
    odom_err = np.hypot(*(odom[:, :2] - truth[:, :2]).T)
    assert ate < 0.03 and np.degrees(np.sqrt(np.mean(d[:, 2] ** 2))) < 1.0
    assert np.sqrt(np.mean(odom_err**2)) > 10 * ate  # the map did the work, not the odometry
    assert 500 <= amcl.latest.n_particles < 2000  # KLD shrank the cloud once it converged


def test_an_initial_pose_off_the_map_or_in_a_wall_is_a_clear_error():
    amcl = Amcl(_box_map(), AmclConfig(), seed=0)
    with pytest.raises(ValueError, match=r"initial pose \(9\.000, 1\.000\) is not on a free cell"):
        amcl.set_pose(np.array([9.0, 1.0, 0.0]))
    with pytest.raises(ValueError, match="not on a free cell"):
        amcl.set_pose(np.array([-0.02, 1.0, 0.0]))  # on the west wall
    with pytest.raises(RuntimeError, match="set_pose or global_localization"):
        Amcl(_box_map()).add_scan(0.0, np.zeros((5, 2)), np.zeros(3))


def test_sensor_resetting_draws_the_injected_particles_where_the_scan_fits():
    grid = _box_map()
    pf = ParticleFilter(FreeSpace(grid), np.random.default_rng(6), 100, 1000, recovery_ratio=0.8)
    pf.init_gaussian(np.array([1.0, 1.0, 0.0]), np.diag([1e-4, 1e-4, 1e-4]), 1000)
    for _ in range(12):
        pf.weigh(np.full(len(pf.particles), -0.6 * 60), 60, -0.6)
    for _ in range(10):
        pf.weigh(np.full(len(pf.particles), -2.0 * 60), 60, -0.6)
    assert pf.injection_probability > 0.3
    truth = np.array([3.0, 2.0, 1.0])

    def score(poses: np.ndarray) -> np.ndarray:  # a scan that fits only near the truth
        d = se2.relative(np.broadcast_to(truth, poses.shape), poses)
        return -60.0 * (np.hypot(d[:, 0], d[:, 1]) / 0.1 + np.abs(d[:, 2]) / 0.05)

    pf.maybe_resample(score, candidates=20000, n_beams=60)
    near = np.hypot(pf.particles[:, 0] - 3.0, pf.particles[:, 1] - 2.0) < 0.5
    assert pf.injected > 0.15 * len(pf.particles) and near.sum() >= 0.9 * pf.injected  # not spread: where the scan fits


def _replay(amcl: Amcl, scans, odom, swap=None):  # noqa: ANN001
    """Estimates over the scans; ``swap(k, scan) -> points`` replaces scan k's end points (None: keep)."""
    out = []
    for k, (s, o) in enumerate(zip(scans, odom)):
        pts = scan_to_points(s.angles, s.ranges)
        if swap is not None:
            pts = swap(k, s, pts)
        out.append(amcl.add_scan(s.stamp, pts, o))
    return out


def test_a_momentary_misfit_relocalises_nothing_and_a_lasting_one_re_initialises_once():
    from slam_synthetic import raycast

    grid, scans, truth, odom = _synthetic(20.0, 7)
    occ, origin = make_world()
    elsewhere = np.array([13.0, 9.0, 2.0])  # another place of the floor: scans that fit nowhere near the estimate

    def foreign(k, s, pts):  # noqa: ANN001, ANN202
        return scan_to_points(s.angles, raycast(occ, origin, elsewhere, s.angles, 12.0)) if 30 <= k < 34 else pts

    amcl = Amcl(grid, AmclConfig(), seed=7)
    amcl.set_pose(truth[0])
    est = _replay(amcl, scans, odom, foreign)  # 4 scans (0.7 s < lost_after_s 1.5 s) from elsewhere: people, a door
    assert min(e.hits for e in est[30:34]) < 0.3 < min(e.hits for e in est[:30])  # the detector saw the misfit
    assert amcl.relocalizations == 0 and amcl.pf.injected == 0  # and injected nothing
    d = se2.relative(truth, np.array([e.pose for e in est]))
    err = np.hypot(d[:, 0], d[:, 1])
    assert err.max() < 0.2 and err[45:].max() < 0.05  # the foreign scans pulled it a little; no jump

    # kidnapped at scan 30: carried to the other side of the central block (half a turn about the floor's
    # centre: free there too), the odometry knowing nothing of it
    carry = np.array([16.0, 12.0, np.pi])
    moved = [truth[k] if k < 30 else se2.compose(carry, truth[k]) for k in range(len(truth))]
    rng = np.random.default_rng(9)

    def carried(k, s, pts):  # noqa: ANN001, ANN202
        if k < 30:
            return pts
        r = raycast(occ, origin, moved[k], s.angles, 12.0) + rng.normal(0.0, 0.01, len(s.angles))
        return scan_to_points(s.angles, r)

    amcl = Amcl(grid, AmclConfig(), seed=7)
    amcl.set_pose(truth[0])
    est = _replay(amcl, scans, odom, carried)
    stamps = np.array([e.stamp for e in est])
    reloc = [e.stamp for e in est if e.relocalized]
    assert len(reloc) >= 1 and 1.5 <= reloc[0] - stamps[30] <= 2.5  # noticed after lost_after_s of misfit
    d = se2.relative(np.array(moved), np.array([e.pose for e in est]))
    err = np.hypot(d[:, 0], d[:, 1])
    assert err[31] > 2.0 and np.all(err[stamps > reloc[0] + 3.0] < 0.05)  # then back on the truth
    assert amcl.pf.injected >= AmclConfig().global_particles


def test_field_refinement_recovers_a_pose_offset_to_sub_cell_accuracy():
    from localization.scan_refine import FieldRefiner

    grid, scans, truth, _ = _synthetic(5.0, 8)
    field = LikelihoodField(grid)
    refiner = FieldRefiner(grid, field.distance_m)
    errs = []
    for k in range(0, len(scans), 3):
        pts = scan_to_points(scans[k].angles, scans[k].ranges)
        out, inliers = refiner.refine(pts, se2.compose(truth[k], np.array([0.06, -0.04, 0.03])))
        d = se2.relative(truth[k], out)
        errs.append((math.hypot(d[0], d[1]), abs(d[2])))
        assert inliers > 0.8
    errs = np.array(errs)
    assert errs[:, 0].max() < 0.025 and errs[:, 1].max() < 0.01  # from 7 cm / 1.7 deg off to under half a cell


def test_a_refine_method_that_does_not_exist_is_a_clear_error():
    with pytest.raises(ValueError, match="refine_method must be one of field, icp, got 'ndt'"):
        Amcl(_box_map(), AmclConfig(refine=True, refine_method="ndt"))
