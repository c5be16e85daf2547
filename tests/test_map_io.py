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


def _ros_map(tmp_path: Path, pixels: np.ndarray, image: str = "ros.pgm", **meta) -> Path:
    """A map_server map as another tool would write it: image + YAML (defaults as ROS map_saver)."""
    Image.fromarray(pixels.astype(np.uint8), mode="L").save(tmp_path / image)
    full = {"image": image, "resolution": 0.1, "origin": [1.0, 2.0, 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.196, **meta}
    (tmp_path / "ros.yaml").write_text(yaml.safe_dump(full))
    return tmp_path / "ros.yaml"


def test_a_ros_map_in_scale_mode_keeps_the_shades_between_the_thresholds(tmp_path: Path) -> None:
    pixels = np.array([[0, 50, 128, 230, 254, 255]])  # p = 1.0, 0.80, 0.50, 0.10, 0.004, 0.0
    grid = read_map(_ros_map(tmp_path, pixels, mode="scale"))
    p = (255 - pixels[0]) / 255
    mid = int(np.round(99 * (p[2] - 0.196) / (0.65 - 0.196)))
    np.testing.assert_array_equal(grid.data[0], [100, 100, mid, 0, 0, 0])
    trinary = read_map(_ros_map(tmp_path, pixels, mode="trinary"))
    np.testing.assert_array_equal(trinary.data[0], [100, 100, -1, 0, 0, 0])
    assert grid.resolution == 0.1 and grid.origin == (1.0, 2.0, 0.0)


def test_negate_swaps_black_and_white_and_a_png_image_loads_like_a_pgm(tmp_path: Path) -> None:
    pixels = np.array([[0, 254], [205, 255]])
    plain = read_map(_ros_map(tmp_path, pixels))
    np.testing.assert_array_equal(plain.data, [[-1, 0], [100, 0]])  # row 0 = the image's bottom row
    negated = read_map(_ros_map(tmp_path, pixels, negate=1))
    np.testing.assert_array_equal(negated.data, [[100, 100], [0, 100]])  # p = pixel / 255: 205 -> 0.80, occupied
    png = read_map(_ros_map(tmp_path, pixels, image="ros.png"))
    np.testing.assert_array_equal(png.data, plain.data)


def test_a_corrupt_pgm_or_an_unknown_mode_is_an_error_naming_the_file(tmp_path: Path) -> None:
    path = _ros_map(tmp_path, np.zeros((4, 4)))
    (tmp_path / "ros.pgm").write_bytes(b"P5\n400 400\n255\n" + b"\x00" * 37)  # header promises more than is there
    with pytest.raises(MapFormatError, match=r"ros\.pgm: cannot read image"):
        read_map(path)
    (tmp_path / "ros.pgm").write_bytes(b"this is not an image")
    with pytest.raises(MapFormatError, match=r"ros\.pgm: cannot read image"):
        read_map(path)
    path = _ros_map(tmp_path, np.zeros((4, 4)), mode="fancy")
    with pytest.raises(MapFormatError, match=r"ros\.yaml: mode 'fancy' unknown; map_server modes: trinary, scale, raw"):
        read_map(path)
