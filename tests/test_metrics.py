"""Run metrics: ATE without alignment, map precision/recall/chamfer against a raster."""

from __future__ import annotations

import numpy as np

from slam.map_io import GridMap
from spider.session.metrics import ate_rmse_m, map_scores, wall_surface


def _box_room(size_cells: int = 60, res: float = 0.05, shift_cells: int = 0) -> GridMap:
    data = np.zeros((size_cells, size_cells), dtype=np.int8)
    data[:, :3] = data[:, -3:] = data[:3, :] = data[-3:, :] = 100  # walls 3 cells thick
    return GridMap(np.roll(data, shift_cells, axis=1), res, (0.0, 0.0, 0.0))


def test_ate_is_the_rmse_of_the_position_error_without_alignment():
    t = np.arange(10.0)
    truth = np.stack([t * 0.1, np.zeros(10), np.zeros(10)], axis=1)
    est = truth + [0.03, -0.04, 0.5]  # 5 cm off everywhere; heading does not count
    assert np.isclose(ate_rmse_m(t, est, t, truth), 0.05)
    # a constant offset is NOT aligned away, and unmatched stamps are skipped
    assert np.isclose(ate_rmse_m(np.append(t, 99.0), np.vstack([est, [0, 0, 0]]), t, truth), 0.05)


def test_a_perfect_map_scores_one_and_a_shifted_map_loses_precision():
    truth = _box_room()
    perfect = map_scores(truth, truth)
    assert perfect["map_precision"] == 1.0 and perfect["map_recall"] == 1.0 and perfect["map_chamfer_m"] < 0.03
    one_cell = map_scores(_box_room(shift_cells=1), truth)  # within one cell: still counted
    assert one_cell["map_precision"] == 1.0
    far = map_scores(_box_room(shift_cells=4), truth)  # 20 cm off
    assert far["map_precision"] < 0.9 and far["map_chamfer_m"] > 0.05


def test_recall_counts_only_the_wall_surface_facing_free_space():
    truth = _box_room()
    surface = wall_surface(truth)
    assert surface.sum() < truth.occupied().sum()  # the inside of the 3-cell walls is not surface
    only_surface = GridMap(np.where(surface, 100, 0).astype(np.int8), truth.resolution, truth.origin)
    assert map_scores(only_surface, truth)["map_recall"] == 1.0
