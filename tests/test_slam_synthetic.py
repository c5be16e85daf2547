"""SlamEngine on scans ray-cast from a known raster along a known loop path (tests/slam_synthetic.py)."""

import numpy as np
import pytest

import se2
from slam import SlamConfig, SlamEngine
from slam_synthetic import loop_path, make_world, simulate


@pytest.fixture(scope="module")
def one_lap():
    """80 s at 0.4 m/s (about 31 m, one lap), 360-beam rotating head at 5.5 Hz, 1 cm range noise."""
    return simulate(80.0, np.random.default_rng(0))


def run(scans, initial_pose, config, odometry=None):  # noqa: ANN001, ANN201
    engine = SlamEngine(config, initial_pose=initial_pose)
    for k, scan in enumerate(scans):
        engine.add_scan(scan, None if odometry is None else odometry[k])
    engine.finish()
    return engine


def test_the_synthetic_path_is_thirty_metres_long_and_collision_free(one_lap):
    scans, truth = one_lap
    length = np.sum(np.hypot(*np.diff(truth[:, :2], axis=0).T))
    occ, _ = make_world()
    cells = np.floor(truth[:, :2] / 0.05).astype(int)
    assert length >= 30.0
    assert not occ[cells[:, 1], cells[:, 0]].any()


def test_without_odometry_the_trajectory_error_is_below_two_centimetres(one_lap):
    scans, truth = one_lap
    engine = run(scans, truth[0], SlamConfig.for_lidar_360())
    stamps, poses = engine.trajectory()
    assert len(poses) == len(scans)
    np.testing.assert_allclose(stamps, [s.stamp for s in scans])
    ate = np.sqrt(np.mean(np.sum((poses[:, :2] - truth[:, :2]) ** 2, axis=1)))
    assert ate <= 0.02, f"ATE {ate:.4f} m"
    heading = np.abs(se2.wrap(poses[:, 2] - truth[:, 2]))
    assert np.degrees(np.mean(heading)) < 0.5


def test_a_loop_with_drifting_odometry_is_closed_and_the_error_after_closure_is_below_three_centimetres():
    rng = np.random.default_rng(1)
    scans, truth = simulate(110.0, rng, speed_mps=0.45)  # 1.5 laps: the start is seen again
    # odometry: true increments scaled by 1.05 with a yaw drift of 1.5 deg per metre, plus noise
    odom = [truth[0].copy()]
    for a, b in zip(truth[:-1], truth[1:]):
        d = se2.relative(a, b)
        dist = np.hypot(d[0], d[1])
        d = np.array([1.05 * d[0], 1.05 * d[1], d[2] + np.deg2rad(1.5) * dist]) + rng.normal(0, [0.002, 0.002, 0.001])
        odom.append(se2.compose(odom[-1], d))
    odom = np.array(odom)
    end_drift = np.hypot(*(odom[-1, :2] - truth[-1, :2]))
    assert end_drift > 1.0  # the odometry alone is far off
    engine = run(scans, truth[0], SlamConfig.for_lidar_360(), odom)
    assert engine.loop_closures >= 1
    _, poses = engine.trajectory()
    ate = np.sqrt(np.mean(np.sum((poses[:, :2] - truth[:, :2]) ** 2, axis=1)))
    assert ate <= 0.03, f"ATE {ate:.4f} m"


def test_every_scan_gets_a_pose_and_the_map_shows_the_walls(one_lap):
    scans, truth = one_lap
    engine = run(scans[:120], truth[0], SlamConfig.for_lidar_360())
    stamps, poses = engine.trajectory()
    assert poses.shape == (120, 3) and np.all(np.isfinite(poses))
    grid = engine.occupancy_map(0.05)
    occ, _ = make_world()
    walls = grid.cell_centers(grid.occupied())
    cells = np.floor(walls / 0.05).astype(int)
    inside = (cells[:, 0] >= 0) & (cells[:, 1] >= 0) & (cells[:, 0] < occ.shape[1]) & (cells[:, 1] < occ.shape[0])
    near = np.zeros(len(walls), bool)
    for dr in (-1, 0, 1):  # occupied map cells lie on (or next to) true wall cells
        for dc in (-1, 0, 1):
            r = np.clip(cells[:, 1] + dr, 0, occ.shape[0] - 1)
            c = np.clip(cells[:, 0] + dc, 0, occ.shape[1] - 1)
            near |= occ[r, c]
    assert inside.all() and near.mean() > 0.95
    debug = engine.debug()
    assert debug["correlation_grid"].ndim == 2 and debug["score_grid"].ndim == 2


def test_loop_path_is_continuous():
    t = np.arange(0, 100, 0.01)
    p = loop_path(t)
    step = np.hypot(*np.diff(p[:, :2], axis=0).T)
    assert step.max() < 0.01
    assert np.abs(se2.wrap(np.diff(p[:, 2]))).max() < 0.01


def test_empty_scans_and_a_robot_standing_still_keep_finite_poses():
    scans, truth = simulate(4.0, np.random.default_rng(2), speed_mps=0.0)
    blank = [type(s)(s.stamp, s.angles, np.full_like(s.ranges, np.nan), s.offsets) for s in scans[:3]]
    engine = SlamEngine(SlamConfig.for_lidar_360(), initial_pose=truth[0])
    results = [engine.add_scan(s) for s in blank + scans[3:]]
    engine.finish()
    _, poses = engine.trajectory()
    assert len(poses) == len(scans) and np.all(np.isfinite(poses))
    assert np.max(np.hypot(*(poses[:, :2] - truth[0, :2]).T)) < 0.01  # standing still stays put
    assert results[-1].score > 0.3
