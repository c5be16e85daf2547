"""Tests of the ROS map_server / Nav2 map reader and writer (slam/map_io.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from slam.map_io import GridMap, MapFormatError, read_map, write_map


def test_a_map_round_trips_through_yaml_and_pgm(tmp_path: Path) -> None:
    data = np.full((4, 6), -1, dtype=np.int8)
    data[1:3, 1:5] = 0
    data[0, :] = 100
    grid = GridMap(data=data, resolution=0.05, origin=(-1.0, 2.5, 0.0))
    path = write_map(tmp_path / "map.yaml", grid)
    assert (tmp_path / "map.pgm").is_file() and (tmp_path / "map.png").is_file()
    back = read_map(path)
    np.testing.assert_array_equal(back.data, data)
    assert back.resolution == 0.05 and back.origin == (-1.0, 2.5, 0.0)


def test_a_small_known_map_loads_with_nav2_conventions(tmp_path: Path) -> None:
    """3 x 2 pixels, top row first in the file: the bottom-left pixel is the origin cell."""
    pixels = np.array([[0, 254, 205], [254, 254, 0]], dtype=np.uint8)  # top row: occupied free unknown
    Image.fromarray(pixels, mode="L").save(tmp_path / "known.pgm")
    (tmp_path / "known.yaml").write_text(yaml.safe_dump({
        "image": "known.pgm", "mode": "trinary", "resolution": 0.1, "origin": [2.0, -1.0, 0.0],
        "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196,  # as map_saver writes: 205 stays unknown
    }))
    grid = read_map(tmp_path / "known.yaml")
    np.testing.assert_array_equal(grid.data, [[0, 0, 100], [100, 0, -1]])  # row 0 = lowest y (the file's last row)
    # the occupied pixel at the bottom right covers x in [2.2, 2.3], y in [-1.0, -0.9]
    np.testing.assert_allclose(grid.cell_centers(grid.data == 100), [[2.25, -0.95], [2.05, -0.85]])
    np.testing.assert_array_equal(grid.world_to_cell(np.array([[2.25, -0.95]])), [[0, 2]])
    # written back: occupied 0, free 254, unknown 205, same image
    write_map(tmp_path / "out.yaml", grid)
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "out.pgm")), pixels)
    meta = yaml.safe_load((tmp_path / "out.yaml").read_text())
    assert meta["origin"] == [2.0, -1.0, 0.0] and meta["image"] == "out.pgm" and meta["negate"] == 0


def test_missing_keys_and_images_are_named(tmp_path: Path) -> None:
    (tmp_path / "a.yaml").write_text("image: a.pgm\nresolution: 0.05\n")
    with pytest.raises(MapFormatError, match="missing key 'origin'"):
        read_map(tmp_path / "a.yaml")
    (tmp_path / "b.yaml").write_text("image: nope.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFormatError, match="image 'nope.pgm' not found"):
        read_map(tmp_path / "b.yaml")
    (tmp_path / "c.yaml").write_text("image: c.pgm\nresolution: -1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFormatError, match="resolution must be > 0"):
        read_map(tmp_path / "c.yaml")
