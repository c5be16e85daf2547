"""SLAM stress suite, the CI part: generated buildings are sound worlds, and SLAM holds in a small one.

The whole suite (50 buildings, drift x1 and x3, on Ray) is scripts/bench_slam_stress.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from spider.robot.description import load_description
from spider.robot.footprint import footprint_radius_m
from spider_sim.worlds.buildings import KINDS, Building, clip_route, generate, small_corridor, small_ring, write_world
from spider_eval.stress import clearance_m, gait_walk, kinematic_walk, record_kinematic, replay_kinematic
from spider_eval.walk_cache import cached_record
from spider_sim.worlds.world import load_world


def _clearance_m(b) -> np.ndarray:  # noqa: ANN001
    free = b.grid.data == 0
    return ndimage.distance_transform_edt(free) * b.grid.resolution


def _at(b, xy: np.ndarray, img: np.ndarray) -> np.ndarray:  # noqa: ANN001
    rc = b.grid.world_to_cell(xy)
    return img[rc[:, 0], rc[:, 1]]


@pytest.mark.parametrize("seed", range(8))
def test_generated_buildings_are_walkable_worlds_with_loops(seed, tmp_path):
    b = generate(seed)
    assert b.kind == KINDS[seed % 4]
    again = generate(seed)
    assert np.array_equal(b.grid.data, again.grid.data) and np.array_equal(b.route, again.route)
    assert not np.array_equal(b.grid.data.shape, generate(seed + 4).grid.data.shape) or not np.array_equal(
        b.grid.data, generate(seed + 4).grid.data)
    # the route runs through free space, clear of the walls by more than the robot's half width
    pts = np.concatenate([a + (c - a) * np.linspace(0, 1, 200)[:, None] for a, c in zip(b.route[:-1], b.route[1:])])
    assert _at(b, pts, _clearance_m(b)).min() > 0.35
    assert np.allclose(b.route[0], b.spawn[:2])
    # it comes back: some later point of the route is within 1 m of an earlier one, 20 m of route apart
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    far = np.abs(s[:, None] - s[None, ::10]) > 20.0
    near = np.hypot(pts[:, None, 0] - pts[None, ::10, 0], pts[:, None, 1] - pts[None, ::10, 1]) < 1.0
    assert (far & near).any()
    if b.kind == "ring":
        assert all(20.0 <= v <= 60.0 for v in b.params["block_m"])
    # as a world file: load_world reads it back, spawn and raster unchanged
    world = load_world(write_world(b, tmp_path))
    assert np.allclose(world.spawn, b.spawn, atol=1e-6)
    assert np.array_equal(world.grid.data, b.grid.data)


@pytest.mark.parametrize("seed", range(50))
def test_every_suite_route_clears_the_walls_by_more_than_the_footprint(seed):
    """The benchmark's 50 buildings: the spider's neutral feet stay clear of every wall along the whole route
    (the hall's lap once ran 0.4 m from a pillar row that stood half a pitch from the far wall)."""
    b = generate(seed)
    pts = np.concatenate([a + (c - a) * np.linspace(0, 1, 400)[:, None] for a, c in zip(b.route[:-1], b.route[1:])])
    assert clearance_m(b, pts).min() > footprint_radius_m(load_description()) + 0.2  # room for the follower to wander


def test_a_walk_through_a_wall_is_flagged_collided_not_scored_as_slam():
    b = small_ring(0)
    wall_y = float(b.grid.cell_centers(b.grid.data == 100)[:, 1].min()) + 0.3  # inside the southern outer wall band
    bad = Building(name="through-wall", kind="ring", seed=0, grid=b.grid, spawn=b.spawn,
                   route=np.array([b.route[0], [b.route[0, 0], wall_y + 0.1]]))
    row = kinematic_walk(bad, seed=0)
    assert row["collided"] and row["clearance_m"] < row["footprint_m"]
    ok = kinematic_walk(b, seed=0, max_route_m=3.0)
    assert not ok["collided"] and ok["clearance_m"] > ok["footprint_m"]


def test_a_featureless_corridor_is_carried_by_the_learned_odometry_scale():
    """Real drift (the gait under-reports forward motion by about 4 %), a 30 m plain corridor between two rooms
    walked once: in its middle no end is within the lidar's range, so only the odometry knows the distance.
    The scale learned where matching holds (the start room, the first metres) carries it: centimetres at the
    far room, where the raw scale would put it a metre short. Across the axis the walls hold it: the walk
    stands still for its first second, as a robot starts from rest (a first scan smeared by walking at once,
    with no velocity yet to de-skew it, tilted the map by 0.2 deg: 10 cm off sideways at the far end)."""
    row = kinematic_walk(small_corridor(), seed=0, speed_mps=0.3)
    truth, odom = row["_truth"], row["_odom"]
    ratio = np.hypot(*np.diff(truth[:, :2], axis=0).T).sum() / np.hypot(*np.diff(odom[:, :2], axis=0).T).sum()
    assert ratio - 1.0 > 0.02  # the odometry really under-reports
    assert row["degenerate_directions"] > 100  # matching was degenerate along the axis on many scans
    assert abs(row["odometry_scale"][0] - ratio) < 0.005
    assert row["ate_m"] <= 0.05 and row["final_error_m"] <= 0.06
    assert np.abs(row["_poses"][:, 1] - truth[:, 1]).max() < 0.03
    assert row["map_precision"] >= 0.95


@pytest.mark.parametrize("room_m", [5.606, 5.686])
def test_a_plain_corridor_does_not_turn_the_map_whatever_the_walls_phase_to_the_grid(room_m):
    """30 m of plain corridor walked once with the real drift, at two offsets of the walls to the 5 cm cells
    (5.686: the suite's corridor-002, walls 7 mm off a cell boundary; 5.606: 7 mm the other way). With
    axis-aligned submaps and body-frame voxels the walls sat at one phase to the cells in every scan and
    submap and every match turned the heading the same way (0.19 deg along the corridor, the far room 3.7 /
    6.1 cm aside, 3.1 / 5.0 cm sideways); dithered grids (slam/dither.py) leave millimetres."""
    b = small_corridor(30.0, room_m)
    row = kinematic_walk(b, seed=0, speed_mps=0.3)
    truth, poses = row["_truth"], row["_poses"]
    corridor = (truth[:, 0] > room_m) & (truth[:, 0] < room_m + 30.0)
    assert corridor.sum() > 300
    assert np.abs(poses[corridor, 1] - truth[corridor, 1]).max() < 0.01
    assert row["final_error_m"] < 0.015


def test_a_cached_walk_replays_as_the_walk_and_is_keyed_by_its_inputs(tmp_path):
    """The stress bench's cache (spider_eval/walk_cache.py): the stored record gives the same SLAM run as a
    fresh walk, at any drift scale; other inputs (here the seed) are another entry, never this one."""
    b = small_ring(0)
    first, hit1 = cached_record(b, 0, tmp_path, max_route_m=2.0)
    again, hit2 = cached_record(b, 0, tmp_path, max_route_m=2.0)
    other, hit3 = cached_record(b, 1, tmp_path, max_route_m=2.0)
    assert (hit1, hit2, hit3) == (False, True, False) and len(list(tmp_path.glob("*.npz"))) == 2
    assert not np.array_equal(other.noise_z, first.noise_z)
    fresh = record_kinematic(b, 0, max_route_m=2.0)
    for k in (1.0, 3.0):
        a, c = replay_kinematic(b, again, k), replay_kinematic(b, fresh, k)
        assert np.array_equal(a["_poses"], c["_poses"]) and np.array_equal(a["_odom"], c["_odom"])
    assert not np.array_equal(replay_kinematic(b, again, 1.0)["_odom"], replay_kinematic(b, again, 3.0)["_odom"])


def test_repeated_doors_look_alike():
    """The ring's door niches are identical: the walls around two doors are the same raster."""
    b = generate(0)
    occ = b.grid.data == 100
    south = occ[: int(1.5 / b.grid.resolution)]  # the southern outer wall band with its niches
    cols = np.flatnonzero(~south[: int(0.45 / b.grid.resolution)].any(axis=0) & south.any(axis=0))  # niche columns
    runs = np.split(cols, np.flatnonzero(np.diff(cols) > 1) + 1)
    assert len(runs) >= 4
    w = min(len(r) for r in runs)
    patches = [south[:, r[0]:r[0] + w] for r in runs[1:-1]]
    assert all(np.array_equal(patches[0], p) for p in patches[1:])


def test_kinematic_walk_closes_the_small_ring_with_three_times_the_drift():
    row = kinematic_walk(small_ring(0), seed=0, drift_scale=3.0)
    assert row["odometry_ate_m"] > 0.2  # the drift is real
    assert row["ate_m"] <= 0.05
    assert row["ate_m"] < 0.25 * row["odometry_ate_m"]
    assert row["map_precision"] >= 0.95 and row["map_recall"] >= 0.8
    assert row["loop_closures"] >= 1


def test_gait_walk_maps_the_small_ring():
    """The real gait in MuJoCo along 16 m of the small ring's route (two corners), SLAM on its odometry."""
    b = small_ring(0)
    b.route = clip_route(b.route, 16.0)
    row = gait_walk(b, seed=0)
    assert row["route_done"] and row["walked_m"] > 14.0
    assert row["ate_m"] <= 0.05
    assert row["ate_m"] < row["odometry_ate_m"]
    assert row["map_precision"] >= 0.95
    assert math.isfinite(row["map_recall"]) and row["map_recall"] > 0.5
