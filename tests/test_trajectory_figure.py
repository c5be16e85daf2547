"""trajectory.png (spider/session/trajectory_figure.py, written by spider/session/outputs.py): the trajectories are
drawn where they are on the map, in their colours, over the SLAM map and (sim) the world's walls."""

from __future__ import annotations

import numpy as np
from PIL import Image

from slam.map_io import GridMap
from spider.session.outputs import write_figure
from spider.session.trajectory_figure import COLOURS, SCALE, TITLE_PX


def _maps() -> tuple[GridMap, GridMap]:
    """A 4 m x 3 m room (5 cm cells, origin (-1, -1)): walls around it; SLAM saw the left half free."""
    truth = np.zeros((60, 80), dtype=np.int8)
    truth[[0, -1], :] = 100
    truth[:, [0, -1]] = 100
    slam = np.full((60, 80), -1, dtype=np.int8)
    slam[1:-1, 1:40] = 0
    slam[1:-1, 0] = 100
    return GridMap(slam, 0.05, (-1.0, -1.0, 0.0)), GridMap(truth, 0.05, (-1.0, -1.0, 0.0))


def _pixel(pic: Image.Image, x: float, y: float) -> tuple[int, int, int]:
    """The colour drawn at world (x, y) [m] on a 60-row map of origin (-1, -1)."""
    col = (x + 1.0) / 0.05 * SCALE
    row = TITLE_PX + (60 - (y + 1.0) / 0.05) * SCALE
    return pic.getpixel((int(col), int(row)))


def test_the_figure_draws_slam_over_odometry_over_truth_on_the_map(tmp_path):
    slam_map, truth_map = _maps()
    t = np.linspace(0.0, 1.0, 50)[:, None]
    slam = np.hstack([t * 2.0, np.zeros_like(t), np.zeros_like(t)])  # along y = 0
    odom = slam + [0.0, 0.5, 0.0]  # drifted: along y = 0.5
    truth = slam + [0.0, -0.5, 0.0]  # along y = -0.5
    metrics = {"sim_s": 12.0, "distance_m": 2.0, "ate_rmse_m": 0.01, "interrupted": "SIGTERM"}
    path = write_figure(tmp_path / "trajectory.png", slam_map, truth_map, slam, odom, truth, metrics, {"world": "room"})
    pic = Image.open(path).convert("RGB")
    assert pic.size == (80 * SCALE, 60 * SCALE + TITLE_PX)
    assert _pixel(pic, 1.0, 0.0) == COLOURS["slam"]
    assert _pixel(pic, 1.0, 0.5) == COLOURS["odometry"]
    assert _pixel(pic, 1.0, -0.5) == COLOURS["truth"]
    assert _pixel(pic, 0.5, 1.5) == (255, 255, 255)  # free space SLAM saw
    assert _pixel(pic, 2.5, 1.5) == (235, 235, 235)  # space it did not see
    assert _pixel(pic, 2.97, 1.5) == (170, 170, 170) and _pixel(pic, -0.98, 1.5) == (0, 0, 0)  # walls: the world's grey, SLAM's black


def test_a_run_that_mapped_nothing_writes_no_figure(tmp_path):
    assert write_figure(tmp_path / "trajectory.png", None, None, np.zeros((0, 3)), np.zeros((0, 3)), None, {}, {}) is None
    assert not (tmp_path / "trajectory.png").exists()
