"""Maps for localisation (localization/map_source.py): checks that name the file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from localization import load_map
from slam.map_io import GridMap, MapFormatError, write_map


def _map(tmp_path: Path) -> Path:
    data = np.full((40, 60), 0, dtype=np.int8)
    data[[0, -1], :] = 100
    data[:, [0, -1]] = 100
    return write_map(tmp_path / "room.yaml", GridMap(data, 0.05, (-1.0, -1.0, 0.0)))


def test_a_map_written_by_write_map_loads_for_localisation(tmp_path: Path) -> None:
    grid = load_map(_map(tmp_path), expected_resolution_m=0.05)
    assert grid.shape == (40, 60) and grid.origin == (-1.0, -1.0, 0.0) and grid.occupied().sum() == 196


@pytest.mark.parametrize("resolution, message", [(0.0, "resolution must be > 0"), (-0.05, "resolution must be > 0"),
                                                 (0.1, "resolution 0.1 m/cell does not match the expected 0.05")])
def test_a_wrong_resolution_is_an_error_naming_the_file(tmp_path: Path, resolution: float, message: str) -> None:
    path = _map(tmp_path)
    meta = yaml.safe_load(path.read_text())
    meta["resolution"] = resolution
    path.write_text(yaml.safe_dump(meta))
    with pytest.raises(MapFormatError, match=rf"room\.yaml: {message}"):
        load_map(path, expected_resolution_m=0.05)


def test_a_rotated_origin_an_empty_map_and_a_corrupt_image_are_errors_naming_the_file(tmp_path: Path) -> None:
    path = _map(tmp_path)
    meta = yaml.safe_load(path.read_text())
    path.write_text(yaml.safe_dump({**meta, "origin": [0.0, 0.0, 0.3]}))
    with pytest.raises(MapFormatError, match=r"room\.yaml: origin yaw 0.3 rad is not supported"):
        load_map(path)
    path.write_text(yaml.safe_dump(meta))
    Image.fromarray(np.full((10, 10), 254, dtype=np.uint8), mode="L").save(tmp_path / "room.pgm")
    with pytest.raises(MapFormatError, match=r"room\.yaml: the map has no occupied cell"):
        load_map(path)
    (tmp_path / "room.pgm").write_bytes(b"P5\n60 40\n255\n\x00\x01")
    with pytest.raises(MapFormatError, match=r"room\.pgm: cannot read image"):
        load_map(path)
