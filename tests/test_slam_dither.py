"""slam/dither.py: turned voxels and submap frames keep the geometry; off (span 0) they are the plain ones."""

from __future__ import annotations

import math

import numpy as np

import se2
from slam.dither import r2, rotate_information, submap_frame, turned_voxel_filter
from slam.preprocess import voxel_filter


def test_turned_voxels_keep_a_wall_where_it_is_and_spread_its_phase():
    rng = np.random.default_rng(0)
    wall = np.stack([rng.uniform(-5, 5, 2000), 1.007 + rng.normal(0, 0.005, 2000)], axis=1)  # 7 mm off a 5 cm boundary
    assert np.array_equal(turned_voxel_filter(wall, 0.05, 3, 0.0), voxel_filter(wall, 0.05))
    means = [turned_voxel_filter(wall, 0.05, i, math.pi / 2)[:, 1].mean() for i in range(40)]
    assert abs(np.mean(means) - 1.007) < 0.0005  # turned, the voxel means sit on the wall on average
    plain = voxel_filter(wall, 0.05)[:, 1].mean()
    assert abs(plain - 1.007) > 2 * abs(np.mean(means) - 1.007)  # body-frame voxels split it at the boundary: biased


def test_submap_frames_are_spread_and_information_turns_with_them():
    frames = np.array([submap_frame(np.array([1.0, 2.0, 0.3]), i, math.pi / 2, 0.05) for i in range(64)])
    assert np.array_equal(submap_frame(np.array([1.0, 2.0, 0.3]), 5, 0.0, 0.05), [1.0, 2.0, 0.0])
    assert np.all(np.abs(frames[:, 2]) <= math.pi / 4) and np.all((frames[:, :2] >= [1.0, 2.0]) & (frames[:, :2] < [1.05, 2.05]))
    assert np.histogram(frames[:, 2], bins=8)[0].min() >= 6  # evenly spread headings (R2)
    assert all(0 <= u < 1 and 0 <= v < 1 for u, v in map(r2, range(100)))
    info_local = np.diag([0.0, 200.0])  # a corridor along local x: nothing along it
    a = 0.4
    in_submap = rotate_information(info_local, -a)  # the same information seen from a grid turned by a
    assert np.allclose(rotate_information(in_submap, a), info_local)
    axis = se2.transform_points(np.array([0.0, 0.0, -a]), np.array([[1.0, 0.0]]))[0]  # the corridor axis in the grid
    assert abs(axis @ in_submap @ axis) < 1e-9
