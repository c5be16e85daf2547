"""Never much worse than odometry (issue 14, item 1): in a corridor with nothing along its axis, scan
matching cannot tell how far the robot went; the estimate keeps the odometry's component along the
axis and takes the across-axis position and heading from the walls. A match far from the odometry
prediction is rejected and counted.
"""

import math
from dataclasses import replace

import numpy as np

from slam import SlamConfig, SlamEngine
from slam_synthetic import RES, Scan, raycast

RATE_HZ = 5.5
SPEED_MPS = 0.4


def corridor() -> tuple[np.ndarray, np.ndarray]:
    """A 100 m long, 2 m wide corridor of two plain walls (occupied (H, W), origin): no feature along x."""
    occ = np.zeros((int(2.4 / RES), int(100 / RES)), dtype=bool)
    occ[: int(0.2 / RES)] = True
    occ[-int(0.2 / RES):] = True
    return occ, np.zeros(2)


def walk(seconds: float, rng: np.random.Generator, along_gain: float, lateral_drift: float):
    """Scans walking along the corridor's axis from x = 30 m (its closed ends stay beyond the 12 m range),
    the true poses and an odometry that over-reports the distance (along_gain) and drifts sideways."""
    occ, origin = corridor()
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    scans, truth, odom = [], [], []
    for i in range(int(seconds * RATE_HZ)):
        t = i / RATE_HZ
        d = SPEED_MPS * t
        pose = np.array([30.0 + d, 1.2, 0.0])
        ranges = raycast(occ, origin, pose, angles, 12.0) + rng.normal(0.0, 0.01, len(angles))
        ranges[rng.random(len(angles)) < 0.03] = np.nan
        scans.append(Scan(t, angles, ranges, np.zeros(len(angles))))
        truth.append(pose)
        odom.append(np.array([30.0 + along_gain * d, 1.2 + lateral_drift * d, 0.0]))
    return scans, np.array(truth), np.array(odom)


def run(scans, odom, config):  # noqa: ANN001, ANN201
    engine = SlamEngine(config, initial_pose=odom[0])
    for scan, o in zip(scans, odom):
        engine.add_scan(scan, o)
    engine.finish()
    return engine


def test_along_a_featureless_corridor_the_estimate_keeps_the_odometry_along_the_axis():
    scans, truth, odom = walk(40.0, np.random.default_rng(3), along_gain=1.1, lateral_drift=0.01)
    engine = run(scans, odom, SlamConfig.for_lidar_360())
    _, poses = engine.trajectory()
    walked = odom[-1, 0] - odom[0, 0]
    assert walked > 17.0
    # along the axis: the odometry's 1.6 m of over-reporting is kept (the walls cannot contradict it)
    assert np.abs(poses[:, 0] - odom[:, 0]).max() < 0.05 * walked
    assert abs((poses[-1, 0] - poses[0, 0]) / walked - 1.0) < 0.05
    # across the axis and in heading the walls win over the odometry's 0.16 m of sideways drift
    assert np.abs(poses[:, 1] - truth[:, 1]).max() < 0.05 < abs(odom[-1, 1] - truth[-1, 1])
    assert np.abs(poses[:, 2]).max() < np.deg2rad(2.0)
    assert engine.local.degenerate > 0.5 * len(scans)


def test_a_match_far_from_the_odometry_is_rejected_and_the_odometry_kept():
    # the odometry jumps by 3 m in one scan (a kidnapped robot, a wrong log line): the matcher would
    # snap back to the walls it knows; the prediction from the odometry is far beyond the gate, so the
    # estimate follows the odometry there instead of inventing a position
    scans, truth, odom = walk(10.0, np.random.default_rng(4), along_gain=1.0, lateral_drift=0.0)
    cfg = SlamConfig.for_lidar_360()
    odom[30:, 2] += 2.0  # a 115 deg heading jump from scan 30 on: no match can be that far and right
    engine = run(scans, odom, cfg)
    _, poses = engine.trajectory()
    assert engine.local.odometry_fallbacks >= 1
    assert abs(poses[30, 2] - odom[30, 2]) < 0.1


def test_scans_with_no_usable_return_are_counted_and_keep_the_odometry():
    scans, truth, odom = walk(3.0, np.random.default_rng(5), along_gain=1.0, lateral_drift=0.0)
    n = len(scans[0].angles)
    odd = [Scan(scans[5].stamp, scans[5].angles, np.full(n, 12.0 + 1.0), scans[5].offsets),  # all beyond max range
           Scan(scans[6].stamp, np.zeros(0), np.zeros(0), np.zeros(0)),  # empty
           Scan(scans[7].stamp, scans[7].angles, np.full(n, np.nan), scans[7].offsets)]  # all NaN
    scans[5:8] = odd
    engine = run(scans, odom, SlamConfig.for_lidar_360())
    _, poses = engine.trajectory()
    assert engine.empty_scans == 3 and np.all(np.isfinite(poses))
    np.testing.assert_allclose(poses[5:8, :2], odom[5:8, :2], atol=0.03)  # the odometry carried the gap
    assert np.abs(poses[:, :2] - truth[:, :2]).max() < 0.03


def corridor_with_doors(door_until_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The corridor with door niches (0.9 m wide, 0.3 m deep, every 2 m) in both walls up to x = door_until_m."""
    occ, origin = corridor()
    occ = np.concatenate([np.ones((int(0.3 / RES), occ.shape[1]), bool), occ, np.ones((int(0.3 / RES), occ.shape[1]), bool)])
    for x in np.arange(1.0, door_until_m, 2.0):
        c0, c1 = int(x / RES), int((x + 0.9) / RES)
        occ[int(0.3 / RES):int(0.5 / RES), c0:c1] = False  # recess into the lower wall
        occ[-int(0.5 / RES):-int(0.3 / RES), c0:c1] = False
    return occ, origin - np.array([0.0, 0.3])


def test_the_odometry_scale_is_learned_where_matching_holds_and_carries_the_featureless_stretch():
    """Doors for the first 20 m, then 40 m of plain corridor: the gait-like odometry under-reports by 4 %.

    Along the plain stretch the estimate can only follow the odometry; the scale learned by the matches
    among the doors keeps it within centimetres, where the raw odometry would end 1.4 m short.
    """
    occ, origin = corridor_with_doors(20.0)
    rng = np.random.default_rng(11)
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    scans, truth, odom = [], [], []
    for i in range(int(150.0 * RATE_HZ)):  # 60 m at 0.4 m/s, from x = 5 m
        t = i / RATE_HZ
        pose = np.array([5.0 + SPEED_MPS * t, 1.2, 0.0])
        ranges = raycast(occ, origin, pose, angles, 12.0) + rng.normal(0.0, 0.01, len(angles))
        scans.append(Scan(t, angles, ranges, np.zeros(len(angles))))
        truth.append(pose)
        odom.append(np.array([5.0 + 0.96 * SPEED_MPS * t + rng.normal(0, 0.002), 1.2, 0.0]))
    truth, odom = np.array(truth), np.array(odom)
    cfg = SlamConfig.for_lidar_360()
    engine = run(scans, odom, cfg)
    _, poses = engine.trajectory()
    plain = truth[:, 0] > 35.0  # no door within the lidar's 12 m: matching is degenerate along x
    assert plain.sum() > 300 and engine.local.degenerate > 0.3 * plain.sum()
    assert abs(odom[-1, 0] - truth[-1, 0]) > 2.0  # the raw odometry is 2.4 m short at the end
    assert np.abs(poses[:, 0] - truth[:, 0]).max() < 0.1
    assert abs(engine.local.odometry_scale.factors[0] - 1 / 0.96) < 0.01
    # without the calibration the same walk follows the raw odometry's scale along the plain stretch
    off = cfg.with_changes(front_end=replace(cfg.front_end, odometry_scale_decay_m=0.0))
    _, raw = run(scans, odom, off).trajectory()
    assert np.abs(raw[plain, 0] - truth[plain, 0]).max() > 0.5


def test_odometry_scale_fits_what_the_matches_measure_and_ignores_what_is_no_scale():
    from slam.odometry_scale import OdometryScale

    rng = np.random.default_rng(2)
    cal = OdometryScale(decay_m=30.0, min_support_m=2.0, min_support_rad=1.0, max_correction=0.3)
    both = np.array([True, True, True])
    err = np.zeros(3)  # the matched pose's error (5 mm noise), so matched increments are its differences
    for i in range(400):  # 10 m straight: odometry 4 % short, heading drifting 1 deg/m, one wild match
        true = np.array([0.025, 0.0, 0.0])
        odom = np.array([0.024, 0.0, -0.0175 * 0.025])
        new_err = rng.normal(0, 0.005, 3) * [1, 1, 0.1] + ([0.5, 0.0, 0.0] if i == 200 else 0.0)  # one match 0.5 m off
        match, err = true + new_err - err, new_err
        if i < 40:
            assert np.all(cal.factors == 1.0)  # below 2 m of evidence nothing is corrected
        cal.update(odom, match, both)
    assert abs(cal.factors[0] - 0.025 / 0.024) < 0.003
    assert cal.factors[2] == 1.0  # heading drift while walking straight is no scale error
    for _ in range(6):  # six quarter turns in place, the odometry over-reports turns by 5 %
        # the front end's match lags a turn: the scan whose sweep sees it start is matched 1.5 deg ahead
        # of the truth, the one that sees it stop 1.5 deg behind; over the whole turn that cancels
        lag = np.deg2rad(1.5)
        turn = [(0.0, lag)] + [(0.105, 0.1)] * 15 + [(0.105, 0.1 - 2 * lag), (0.0, lag)] + [(0.0, 0.0)] * 3
        for o, m in turn:
            cal.update(np.array([0.0, 0.0, o]), np.array([0.0, 0.0, m]), both)
    assert abs(cal.factors[2] - 0.1 / 0.105) < 0.005
    x_scale = cal.factors[0]
    for _ in range(2000):  # 50 m where the axis is degenerate (the match is the odometry): nothing learned
        cal.update(np.array([0.024, 0.0, 0.0]), np.array([0.024, 0.0, 0.0]), np.array([False, True, True]))
    assert cal.factors[0] == x_scale
    np.testing.assert_allclose(cal.apply(np.array([0.024, 0.01, 0.105])), [0.024 * x_scale, 0.01, 0.105 * cal.factors[2]])
