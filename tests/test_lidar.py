"""The sweeping lidar measures a known box room like an RPLidar A1 would (spider_sim/lidar.py)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from slam.map_io import GridMap, write_map
from spider.robot.description import load_description, neutral_joints
from spider_sim.lidar import SweepingLidar
from spider_sim.robot import SimRobot
from spider_sim.worlds.world import World, add_world_to_spec

DESC = load_description()
SPEC = DESC.lidar
ROOM_M = (6.0, 4.0)  # inner faces of the walls: x in [0, 6], y in [0, 4]
HEIGHT_M = 0.25  # scan plane above the floor


def box_room(res: float = 0.05, wall_cells: int = 3) -> World:
    w, h = round(ROOM_M[0] / res), round(ROOM_M[1] / res)
    data = np.zeros((h + 2 * wall_cells, w + 2 * wall_cells), dtype=np.int8)
    data[:wall_cells], data[-wall_cells:], data[:, :wall_cells], data[:, -wall_cells:] = 100, 100, 100, 100
    grid = GridMap(data=data, resolution=res, origin=(-wall_cells * res, -wall_cells * res, 0.0))
    return World(name="box", yaml_path=Path("box.yaml"), grid=grid, spawn=(3.0, 2.0, 0.0))


def room_distance(x: float, y: float, world_angle: np.ndarray) -> np.ndarray:
    """Analytic distance from (x, y) to the room's walls along each world angle [m]."""
    c, s = np.cos(world_angle), np.sin(world_angle)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (ROOM_M[0] - x) / c, np.where(c < 0, -x / c, np.inf))
        ty = np.where(s > 0, (ROOM_M[1] - y) / s, np.where(s < 0, -y / s, np.inf))
    return np.minimum(tx, ty)


def incidence(x: float, y: float, world_angle: np.ndarray) -> np.ndarray:
    """Angle between each beam and the normal of the wall it meets [rad]."""
    c, s = np.cos(world_angle), np.sin(world_angle)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (ROOM_M[0] - x) / c, np.where(c < 0, -x / c, np.inf))
        ty = np.where(s > 0, (ROOM_M[1] - y) / s, np.where(s < 0, -y / s, np.inf))
    return np.where(tx < ty, np.arccos(np.abs(c)), np.arccos(np.abs(s)))


def sensor_scene(pose: tuple[float, float, float], pitch_rad: float = 0.0, seed: int = 0, **spec_changes):
    """A weightless free body with the lidar site, a body box and a cage around the sensor (group 1)."""
    spec = mujoco.MjSpec()
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.timestep = 0.002
    add_world_to_spec(spec, box_room())
    x, y, yaw = pose
    qz = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    qy = np.array([np.cos(pitch_rad / 2), 0, np.sin(pitch_rad / 2), 0])
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, qz, qy)
    body = spec.worldbody.add_body(name="robot", pos=[x, y, HEIGHT_M - 0.07], quat=quat)
    body.add_freejoint()
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.13, 0.08, 0.025], group=1, mass=1.0)
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.3], pos=[0, 0, 0.07], group=1, contype=0, conaffinity=0, mass=0.01)
    body.add_site(name="lidar", pos=[0, 0, 0.07])
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "lidar")
    lidar = SweepingLidar(model, data, replace(SPEC, **spec_changes), site, np.random.default_rng(seed))
    return model, data, lidar


def sweep(model, data, lidar, seconds: float) -> list:
    for _ in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
        lidar.step(data)
    return lidar.pop_scans()


def test_ranges_match_the_analytic_room_within_a_centimetre_with_ccw_angles() -> None:
    x, y, yaw = 2.2, 1.4, 0.7
    model, data, lidar = sensor_scene((x, y, yaw))
    scans = sweep(model, data, lidar, 0.6)
    assert len(scans) >= 2
    for scan in scans:
        expected = room_distance(x, y, yaw + scan.angles)  # CCW sensor angles + body yaw = world angles
        ok = np.isfinite(scan.ranges)
        assert ok.mean() > 0.85
        assert np.median(np.abs(scan.ranges[ok] - expected[ok])) <= 0.01
        assert np.all(np.abs(scan.ranges[ok] - expected[ok]) < 6 * SPEC.range_noise_m + 1e-3)


@pytest.mark.parametrize("pose", [(3.0, 3.5, 0.0), (0.5, 2.0, np.pi / 2), (5.0, 0.4, np.pi)])
def test_a_wall_on_the_robots_left_appears_at_plus_90_degrees(pose: tuple[float, float, float]) -> None:
    model, data, lidar = sensor_scene(pose, range_noise_m=0.0, dropout_prob=0.0)
    scan = sweep(model, data, lidar, 0.2)[0]
    nearest_deg = np.rad2deg(scan.angles[np.nanargmin(scan.ranges)])
    assert nearest_deg == pytest.approx(90.0, abs=1.5)
    assert np.nanmin(scan.ranges) == pytest.approx(0.5 if pose[1] != 0.4 else 0.4, abs=1e-3)


def test_the_scan_plane_tilts_with_the_body() -> None:
    pitch = np.deg2rad(20.0)  # nose down: the forward beam meets the floor at 70 deg incidence
    model, data, lidar = sensor_scene((3.0, 2.0, 0.0), pitch_rad=pitch, range_noise_m=0.0, dropout_prob=0.0)
    scan = sweep(model, data, lidar, 0.2)[0]
    forward = np.argmin(np.minimum(scan.angles, 2 * np.pi - scan.angles))
    site_height = data.site_xpos[lidar.site_id][2]  # a little below HEIGHT_M: the mast leans too
    assert scan.ranges[forward] == pytest.approx(site_height / np.sin(pitch), abs=0.002)


def test_revolution_rate_and_samples_per_revolution_match_the_spec() -> None:
    model, data, lidar = sensor_scene((3.0, 2.0, 0.3))
    scans = sweep(model, data, lidar, 3.0)
    rate = (len(scans) - 1) / (scans[-1].stamp - scans[0].stamp)
    assert rate == pytest.approx(SPEC.rate_hz, rel=0.05)
    assert len(scans) == pytest.approx(3.0 * SPEC.rate_hz, abs=1)
    for scan in scans:
        assert len(scan.angles) == pytest.approx(SPEC.samples_per_rev, rel=0.05)
        assert np.all(np.diff(scan.angles) > 0) and 0 <= scan.angles[0] and scan.angles[-1] < 2 * np.pi
        assert 0 <= scan.offsets.min() and scan.offsets.max() <= 1 / SPEC.rate_hz + 0.002
        assert scan.offsets[np.argmin(scan.offsets)] == 0.0


def test_the_head_turns_clockwise_in_time_like_the_real_rplidar() -> None:
    model, data, lidar = sensor_scene((3.0, 2.0, 0.0))
    scan = sweep(model, data, lidar, 0.2)[0]
    later = scan.offsets[1:] - scan.offsets[:-1]  # ascending CCW angle -> earlier sample, except at the start
    assert np.mean(later <= 0) > 0.95


def test_angles_and_ranges_are_quantised_like_the_protocol() -> None:
    model, data, lidar = sensor_scene((2.5, 1.5, 0.4))
    scan = sweep(model, data, lidar, 0.2)[0]
    q6 = np.rad2deg(scan.angles) * 64  # 1/64 deg
    np.testing.assert_allclose(q6, np.round(q6), atol=1e-6)
    assert not np.allclose(np.rad2deg(scan.angles), np.round(np.rad2deg(scan.angles)))  # not on whole degrees
    q2 = scan.ranges[np.isfinite(scan.ranges)] * 4000  # 0.25 mm
    np.testing.assert_allclose(q2, np.round(q2), atol=1e-6)
    assert scan.quality.dtype == np.uint8 and scan.quality.max() <= 63
    assert np.array_equal(scan.quality == 0, np.isnan(scan.ranges))


def test_no_returns_beyond_max_range_at_grazing_incidence_or_by_random_dropout() -> None:
    x, y, yaw = 1.0, 1.5, 0.0
    model, data, lidar = sensor_scene((x, y, yaw), range_max_m=3.0, range_noise_m=0.0, dropout_prob=0.0)
    scan = sweep(model, data, lidar, 0.2)[0]
    expected = room_distance(x, y, scan.angles)
    inc = np.rad2deg(incidence(x, y, scan.angles))
    clear = (expected < 2.99) & (inc < SPEC.grazing_dropout_deg - 0.5)
    assert np.all(np.isnan(scan.ranges[expected > 3.01]))
    assert np.all(np.isnan(scan.ranges[inc > SPEC.grazing_dropout_deg + 0.5]))
    assert np.all(np.isfinite(scan.ranges[clear]))
    model, data, lidar = sensor_scene((3.0, 2.0, 0.0), dropout_prob=0.2)
    scans = sweep(model, data, lidar, 1.0)
    lost = np.mean([np.isnan(s.ranges).mean() for s in scans])
    assert lost == pytest.approx(0.2, abs=0.04)


def test_the_same_seed_gives_the_same_scans() -> None:
    a = sweep(*sensor_scene((2.0, 2.0, 0.1), seed=5), 0.4)
    b = sweep(*sensor_scene((2.0, 2.0, 0.1), seed=5), 0.4)
    c = sweep(*sensor_scene((2.0, 2.0, 0.1), seed=6), 0.4)
    assert len(a) == len(b) == len(c) == 2
    np.testing.assert_array_equal(a[1].ranges, b[1].ranges)
    assert not np.array_equal(a[1].ranges, c[1].ranges, equal_nan=True)


def test_the_real_spider_never_sees_itself_and_measures_the_room(tmp_path: Path) -> None:
    world = box_room()
    path = write_map(tmp_path / "box.yaml", world.grid, png=False)
    path.write_text(path.read_text() + "spawn: [2.0, 1.6, 0.5]\n")
    robot = SimRobot(world=path, seed=1, lidar=True)
    robot.set_servo_power(True)
    robot.command_joints(neutral_joints(DESC))
    robot.sleep_until(1.0)
    robot.scans()
    robot.sleep_until(1.5)
    scans = robot.scans()
    assert len(scans) >= 2
    site = robot.ids.lidar_site
    px, py = robot.data.site_xpos[site][:2]
    rot = robot.data.site_xmat[site].reshape(3, 3)
    yaw = np.arctan2(rot[1, 0], rot[0, 0])
    for scan in scans:
        ok = np.isfinite(scan.ranges)
        assert ok.mean() > 0.85 and scan.ranges[ok].min() > 1.0  # nearest wall is 1.6 m away: no leg, no housing
        expected = room_distance(px, py, yaw + scan.angles)
        assert np.median(np.abs(scan.ranges[ok] - expected[ok])) <= 0.01
    # the exclusion matters: cast against every group and the housing around the scan origin answers
    n = 36
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    vec = (np.stack([np.cos(a), np.sin(a), np.zeros(n)], axis=1) @ rot.T).ravel()
    geom, dist = np.zeros(n, dtype=np.int32), np.zeros(n)
    mujoco.mj_multiRay(robot.model, robot.data, robot.data.site_xpos[site], vec, None, 1, -1, geom, dist, None, n, 20.0)
    assert np.all(robot.model.geom_group[geom] >= 1) and dist.max() < 0.1


def test_a_long_gap_between_calls_restarts_the_sweep_without_a_torn_revolution() -> None:
    x, y, yaw = 2.2, 1.4, 0.7
    model, data, lidar = sensor_scene((x, y, yaw))
    sweep(model, data, lidar, 0.1)  # half a revolution
    for _ in range(200):  # 0.4 s of physics the lidar does not see
        mujoco.mj_step(model, data)
    gap_end = data.time
    scans = sweep(model, data, lidar, 0.4)
    assert len(scans) == 2 and scans[0].stamp >= gap_end
    for scan in scans:
        ok = np.isfinite(scan.ranges)
        assert np.median(np.abs(scan.ranges[ok] - room_distance(x, y, yaw + scan.angles)[ok])) <= 0.01
        assert scan.offsets.max() <= 1 / SPEC.rate_hz + 0.002
