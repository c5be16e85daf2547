"""Worlds from floor plans: a ROS map_server YAML + PGM becomes a floor and a few wall boxes.

A world is a map YAML (Nav2 conventions, see slam/map_io.py) whose occupied pixels are walls,
plus the extra key ``spawn: [x, y, yaw]`` (world frame [m, m, rad]) for the robot's start pose.
A built-in name (``models/worlds/<name>.yaml``) and a path to any map YAML work the same; a map
without ``spawn`` starts at the free cell farthest from any non-free cell, yaw 0. Unknown pixels
build no wall (the floor plane spans the whole map). The origin's yaw is ignored (as Nav2's
costmap does); walls are axis-aligned in the map frame.

Walls are geom group 0 (with the floor), so the lidar, which casts against group 0 only, sees
the world and never the robot (group >= 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from scipy import ndimage

from slam.map_io import GridMap, MapFormatError, read_map, read_map_yaml
from spider.errors import ConfigError
from spider.paths import WORLDS_DIR


@dataclass(frozen=True)
class MovableBox:
    """A box the sim can place anywhere at run time (a mocap body): an obstacle that appears mid-run.

    It starts hidden high above the floor (out of the lidar's plane and the robot's reach);
    ``SimRobot.place_box(i, x, y)`` puts it down. Not in the floor plan: the map does not know it.
    """

    half_x_m: float = 0.2
    half_y_m: float = 0.2
    height_m: float = 0.5


HIDDEN_Z_M = 20.0  # where a movable box waits [m]


@dataclass
class World:
    """A floor plan loaded for the sim."""

    name: str
    yaml_path: Path
    grid: GridMap
    spawn: tuple[float, float, float]  # x [m], y [m], yaw [rad] in the world (map) frame
    movable: tuple[MovableBox, ...] = ()  # boxes placed at run time (names movable_<i>)


def builtin_worlds() -> list[str]:
    """Names of the worlds in models/worlds/, sorted."""
    return sorted(p.stem for p in WORLDS_DIR.glob("*.yaml"))


def _resolve(name_or_path: str | Path) -> Path:
    text = str(name_or_path)
    names = ", ".join(builtin_worlds())
    if text.endswith((".yaml", ".yml")) or "/" in text or Path(text).is_file():
        if not Path(text).is_file():
            raise ConfigError(f"world map not found: {text} (built-in worlds: {names})")
        return Path(text)
    path = WORLDS_DIR / f"{text}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown world '{text}'; built-in worlds: {names} (or a path to a map YAML)")
    return path


def default_spawn(grid: GridMap) -> tuple[float, float, float]:
    """The centre of the free cell farthest from any non-free cell, yaw 0."""
    free = grid.data == 0
    if not free.any():
        raise ConfigError("the map has no free cell to spawn on")
    clearance = ndimage.distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1]
    row, col = np.unravel_index(np.argmax(clearance), free.shape)
    res, (ox, oy) = grid.resolution, grid.origin[:2]
    return float(ox + (col + 0.5) * res), float(oy + (row + 0.5) * res), 0.0


def _parse_spawn(meta: dict, grid: GridMap, path: Path) -> tuple[float, float, float]:
    if "spawn" not in meta:
        return default_spawn(grid)
    try:
        spawn = tuple(float(v) for v in meta["spawn"])
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: spawn must be [x, y, yaw] (metres, metres, radians), got {meta['spawn']!r}") from exc
    if len(spawn) != 3 or not np.all(np.isfinite(spawn)):
        raise ConfigError(f"{path}: spawn must be three finite numbers [x, y, yaw], got {meta['spawn']!r}")
    row, col = grid.world_to_cell(np.array(spawn[:2]))
    h, w = grid.shape
    if not (0 <= row < h and 0 <= col < w) or grid.data[row, col] != 0:
        raise ConfigError(f"{path}: spawn {list(spawn[:2])} is not on a free cell of the map")
    return spawn  # type: ignore[return-value]


def load_world(name_or_path: str | Path) -> World:
    """Load a built-in world by name (``room``, ``office``, ``loop``) or any map YAML by path."""
    path = _resolve(name_or_path)
    try:
        meta = read_map_yaml(path)
        grid = read_map(path)
    except MapFormatError as exc:
        raise ConfigError(f"cannot load world: {exc}") from exc
    return World(name=path.stem, yaml_path=path, grid=grid, spawn=_parse_spawn(meta, grid, path))


def wall_boxes(grid: GridMap) -> np.ndarray:
    """Occupied pixels merged into axis-aligned boxes -> (K, 4) [cx, cy, half_x, half_y] [m].

    Greedy maximal rectangles in raster order: from each uncovered occupied pixel, grow a run
    along the row (x), then grow it over the following rows (y) while the whole run is occupied
    and uncovered. The boxes are disjoint and cover exactly the occupied pixels.
    """
    todo = grid.occupied().copy()  # (H, W) pixels not yet covered
    h, w = todo.shape
    boxes: list[tuple[int, int, int, int]] = []  # row0, col0, rows, cols
    for r in range(h):
        c = 0
        row = todo[r]
        while True:
            rest = np.flatnonzero(row[c:])
            if rest.size == 0:
                break
            c0 = c + int(rest[0])
            gaps = np.flatnonzero(~row[c0:])
            c1 = c0 + (int(gaps[0]) if gaps.size else w - c0)  # run is [c0, c1)
            r1 = r + 1
            while r1 < h and todo[r1, c0:c1].all():
                r1 += 1
            todo[r:r1, c0:c1] = False
            boxes.append((r, c0, r1 - r, c1 - c0))
            c = c1
    if not boxes:
        return np.zeros((0, 4))
    b = np.asarray(boxes, dtype=float)  # (K, 4)
    res, (ox, oy) = grid.resolution, grid.origin[:2]
    return np.stack(
        [ox + (b[:, 1] + b[:, 3] / 2) * res, oy + (b[:, 0] + b[:, 2] / 2) * res, b[:, 3] * res / 2, b[:, 2] * res / 2], axis=1
    )


def add_world_to_spec(spec: mujoco.MjSpec, world: World, wall_height_m: float = 0.5) -> np.ndarray:
    """Add a floor plane, the wall boxes (group 0, names ``wall_<i>``) and a light; returns the boxes (K, 4)."""
    if not wall_height_m > 0:
        raise ConfigError(f"wall height must be > 0 m, got {wall_height_m}")
    body = spec.worldbody
    tex = spec.add_texture(name="world_floor_checker", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                           rgb1=[0.55, 0.55, 0.52], rgb2=[0.45, 0.45, 0.43], width=256, height=256)
    mat = spec.add_material(name="world_floor", texrepeat=[1, 1], reflectance=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    h, w = world.grid.shape
    res = world.grid.resolution
    cx, cy = world.grid.origin[0] + w * res / 2, world.grid.origin[1] + h * res / 2
    body.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[cx, cy, 0.0], size=[w * res / 2 + 1, h * res / 2 + 1, 0.5],
                  material="world_floor", group=0)
    boxes = wall_boxes(world.grid)
    for i, (bx, by, hx, hy) in enumerate(boxes):
        body.add_geom(name=f"wall_{i}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[bx, by, wall_height_m / 2],
                      size=[hx, hy, wall_height_m / 2], rgba=[0.78, 0.76, 0.72, 1.0], group=0)
    for i, mb in enumerate(world.movable):
        mbody = body.add_body(name=f"movable_{i}", mocap=True, pos=[cx, cy, HIDDEN_Z_M])
        mbody.add_geom(name=f"movable_{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[mb.half_x_m, mb.half_y_m, mb.height_m / 2],
                       rgba=[0.75, 0.45, 0.2, 1.0], group=0)
    body.add_light(name="sun", pos=[cx, cy, 8.0], dir=[0.0, 0.0, -1.0], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.7, 0.7, 0.7],
                   castshadow=False)
    return boxes
