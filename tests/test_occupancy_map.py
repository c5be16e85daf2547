"""Occupancy map from poses and scans (slam/occupancy_map.py): free along rays, walls at hits, unknown beyond."""

import numpy as np

from slam.map_io import read_map, write_map
from slam.occupancy_map import occupancy_map
from slam.preprocess import scan_to_points
from slam_synthetic import make_world, raycast


def room_scans():  # noqa: ANN201
    occ, origin = make_world()
    angles = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    poses = np.array([[3.0, 3.0, 0.0], [3.5, 3.0, 0.5], [3.0, 3.5, -0.5]])
    return poses, [scan_to_points(angles, raycast(occ, origin, p, angles, 12.0)) for p in poses]


def test_cells_along_the_rays_are_free_and_the_end_cells_occupied():
    poses, scans = room_scans()
    grid = occupancy_map(poses, scans, 0.05)
    # free: the segment from the first sensor to 80 % of the way to each hit
    hits = scans[0] @ np.eye(2) + poses[0, :2]
    mid = poses[0, :2] + 0.8 * (hits - poses[0, :2])
    rc = grid.world_to_cell(mid)
    values = grid.data[rc[:, 0], rc[:, 1]]
    assert np.mean((values >= 0) & (values <= 25)) > 0.97
    rc = grid.world_to_cell(hits)
    assert np.mean(grid.data[rc[:, 0], rc[:, 1]] >= 65) > 0.9


def test_occupied_cells_lie_on_the_true_walls_and_beyond_the_walls_is_unknown():
    poses, scans = room_scans()
    grid = occupancy_map(poses, scans, 0.05)
    occ, _ = make_world()
    centres = grid.cell_centers(grid.occupied())
    cells = np.floor(centres / 0.05).astype(int)
    # ray-cast hits lie on wall faces, so a hit cell is a wall cell or its neighbour
    near = np.zeros(len(cells), bool)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            near |= occ[cells[:, 1] + dr, cells[:, 0] + dc]
    assert near.mean() > 0.98
    outside = grid.world_to_cell(np.array([[-0.3, 5.0], [5.0, -0.3]]))  # behind the outer walls
    for r, c in outside:
        assert grid.data[r, c] == -1


def test_the_map_survives_a_nav2_file_round_trip(tmp_path):
    poses, scans = room_scans()
    grid = occupancy_map(poses, scans, 0.05)
    back = read_map(write_map(tmp_path / "map.yaml", grid))
    assert back.shape == grid.shape and back.origin == grid.origin
    np.testing.assert_array_equal(back.data == 100, grid.data >= 65)
    np.testing.assert_array_equal(back.data == 0, (grid.data >= 0) & (grid.data <= 25))
