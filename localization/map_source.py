"""The map to localise on: a map_server / Nav2 YAML (ours from `spider run`/`spider slam`, or made elsewhere), checked.

Errors are ``MapFormatError`` naming the file: unreadable YAML or image (slam/map_io.py), a
resolution that is not positive or not the one the caller expects, an origin rotated about z
(Nav2's map_server and costmap ignore it; here walls would be misplaced, so it is refused), a map
with no occupied or no free cell (nothing to match, nowhere to be).
"""

from __future__ import annotations

import math
from pathlib import Path

from slam.map_io import GridMap, MapFormatError, read_map


def load_map(yaml_path: str | Path, expected_resolution_m: float | None = None) -> GridMap:
    """Read and check a map for localisation."""
    yaml_path = Path(yaml_path)
    grid = read_map(yaml_path)
    if expected_resolution_m is not None and not math.isclose(grid.resolution, expected_resolution_m, rel_tol=1e-6):
        raise MapFormatError(f"{yaml_path}: resolution {grid.resolution} m/cell does not match the expected "
                             f"{expected_resolution_m} m/cell")
    if abs(grid.origin[2]) > 1e-9:
        raise MapFormatError(f"{yaml_path}: origin yaw {grid.origin[2]} rad is not supported (give a map with origin yaw 0)")
    if not grid.occupied().any():
        raise MapFormatError(f"{yaml_path}: the map has no occupied cell: nothing to localise against")
    if not ((grid.data >= 0) & (grid.data <= 25)).any():
        raise MapFormatError(f"{yaml_path}: the map has no free cell")
    return grid
