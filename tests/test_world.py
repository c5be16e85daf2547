"""Worlds from floor plans: loading, wall boxes, and rays in the built world against the raster."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from slam.map_io import GridMap, write_map
from spider.errors import ConfigError
from spider_sim.worlds.world import add_world_to_spec, builtin_worlds, load_world, wall_boxes

RES = 0.05


def world_model(name: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = mujoco.MjSpec()
    add_world_to_spec(spec, load_world(name), wall_height_m=0.5)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def march(grid: GridMap, origin_xy: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Distance to the first occupied cell along each ray, walking the raster cell by cell (inf: none).

    Amanatides & Woo's grid traversal, all rays in lockstep: every cell a ray passes is visited.
    """
    res, (ox, oy) = grid.resolution, grid.origin[:2]
    occupied = grid.occupied()
    h, w = occupied.shape
    n = len(angles)
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (R, 2) x, y
    with np.errstate(divide="ignore"):
        inv = np.where(np.abs(d) > 1e-12, 1.0 / d, np.inf)  # (R, 2)
    local = (np.asarray(origin_xy) - [ox, oy]) / res  # origin in cell units (x, y)
    cell = np.tile(np.floor(local).astype(int), (n, 1))  # (R, 2) col, row
    step = np.where(d >= 0, 1, -1)  # (R, 2)
    t_next = np.where(d >= 0, cell + 1 - local, local - cell) * res * np.abs(inv)  # (R, 2) [m] to the next boundary
    t_delta = res * np.abs(inv)  # (R, 2)
    t_entry = np.zeros(n)
    hit = np.full(n, np.inf)
    live = np.ones(n, dtype=bool)
    while live.any():
        inside = (cell[:, 0] >= 0) & (cell[:, 0] < w) & (cell[:, 1] >= 0) & (cell[:, 1] < h)
        live &= inside
        occ = np.zeros(n, dtype=bool)
        occ[live] = occupied[cell[live, 1], cell[live, 0]]
        hit[occ] = t_entry[occ]
        live &= ~occ
        axis = (t_next[:, 1] < t_next[:, 0]).astype(int)  # 0: cross a vertical boundary (x), 1: horizontal (y)
        idx = np.arange(n)
        t_entry = np.where(live, t_next[idx, axis], t_entry)
        cell[idx, axis] += np.where(live, step[idx, axis], 0)
        t_next[idx, axis] += np.where(live, t_delta[idx, axis], 0.0)
    return hit


def cast(model: mujoco.MjModel, data: mujoco.MjData, origin: np.ndarray, angles: np.ndarray) -> np.ndarray:
    n = len(angles)
    vec = np.stack([np.cos(angles), np.sin(angles), np.zeros(n)], axis=1).ravel()
    geom, dist = np.zeros(n, dtype=np.int32), np.zeros(n)
    groups = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)
    mujoco.mj_multiRay(model, data, origin, vec, groups, 1, -1, geom, dist, None, n, 100.0)
    return np.where(dist >= 0, dist, np.inf)


@pytest.mark.parametrize("name", ["room", "office", "loop"])
def test_rays_in_a_built_world_agree_with_the_raster_within_one_cell(name: str) -> None:
    world = load_world(name)
    model, data = world_model(name)
    rng = np.random.default_rng(7)
    free = world.grid.cell_centers(world.grid.data == 0)
    origins = np.vstack([world.spawn[:2], free[rng.choice(len(free), 4, replace=False)]])
    angles = np.linspace(0, 2 * np.pi, 360, endpoint=False) + 0.001
    for xy in origins:
        sim = cast(model, data, np.array([xy[0], xy[1], 0.25]), angles)
        raster = march(world.grid, xy, angles)
        assert np.array_equal(np.isinf(sim), np.isinf(raster))
        hit = np.isfinite(sim)
        assert hit.mean() > 0.9  # the built-in worlds are closed
        assert np.max(np.abs(sim[hit] - raster[hit])) <= world.grid.resolution


def ten_metre_plan() -> GridMap:
    """A 10 x 10 m flat: outer walls, inner walls with doorways, furniture and round pillars."""
    occ = np.zeros((200, 200), dtype=bool)
    occ[:3], occ[-3:], occ[:, :3], occ[:, -3:] = True, True, True, True
    occ[98:101, :] = True
    occ[98:101, 30:48] = False  # doorways
    occ[98:101, 140:158] = False
    occ[:, 118:121] = True
    occ[60:78, 118:121] = False
    occ[150:168, 118:121] = False
    for r0, c0, h, w in ((20, 20, 16, 30), (130, 40, 24, 12), (30, 150, 10, 30), (160, 160, 20, 20)):
        occ[r0:r0 + h, c0:c0 + w] = True
    rows, cols = np.indices(occ.shape)
    for cr, cc in ((60, 60), (150, 90), (70, 170)):
        occ |= (rows - cr) ** 2 + (cols - cc) ** 2 <= 25
    return GridMap(data=np.where(occ, 100, 0).astype(np.int8), resolution=RES, origin=(-5.0, -5.0, 0.0))


def rasterise(boxes: np.ndarray, grid: GridMap) -> np.ndarray:
    """How many boxes cover each cell (H, W)."""
    count = np.zeros(grid.shape, dtype=int)
    res, (ox, oy) = grid.resolution, grid.origin[:2]
    for cx, cy, hx, hy in boxes:
        c0, c1 = round((cx - hx - ox) / res), round((cx + hx - ox) / res)
        r0, r1 = round((cy - hy - oy) / res), round((cy + hy - oy) / res)
        count[r0:r1, c0:c1] += 1
    return count


def test_a_ten_metre_plan_with_walls_builds_fewer_than_200_boxes() -> None:
    grid = ten_metre_plan()
    boxes = wall_boxes(grid)
    assert boxes.shape[1] == 4
    assert 10 < len(boxes) < 200
    for name in builtin_worlds():
        assert len(wall_boxes(load_world(name).grid)) < 200


@pytest.mark.parametrize("kind", ["plan", "noise", "office"])
def test_the_boxes_cover_exactly_the_occupied_pixels_once(kind: str) -> None:
    if kind == "plan":
        grid = ten_metre_plan()
    elif kind == "noise":
        data = np.where(np.random.default_rng(3).random((60, 80)) < 0.4, 100, 0).astype(np.int8)
        grid = GridMap(data=data, resolution=0.1, origin=(1.3, -2.0, 0.0))
    else:
        grid = load_world("office").grid
    count = rasterise(wall_boxes(grid), grid)
    assert np.array_equal(count, grid.occupied().astype(int))


def test_the_world_spec_has_a_floor_named_walls_in_group_zero_and_a_light() -> None:
    model, _ = world_model("office")
    walls = [i for i in range(model.ngeom) if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i).startswith("wall_")]
    assert len(walls) == len(wall_boxes(load_world("office").grid))
    assert set(model.geom_group[walls]) == {0}
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert model.geom_type[floor] == mujoco.mjtGeom.mjGEOM_PLANE and model.geom_group[floor] == 0
    assert model.nlight >= 1
    assert np.allclose(model.geom_size[walls, 2], 0.25)  # half of the 0.5 m wall height


@pytest.mark.parametrize("name", ["room", "office", "loop"])
def test_every_built_in_world_loads_and_its_spawn_is_free_with_room_for_the_robot(name: str) -> None:
    world = load_world(name)
    assert world.name == name and world.grid.resolution == RES
    x, y, yaw = world.spawn
    assert np.isfinite(yaw)
    near = np.linalg.norm(world.grid.cell_centers(world.grid.occupied()) - [x, y], axis=1)
    assert near.min() > 0.45  # the spider spans about 0.3 m from its centre
    row, col = world.grid.world_to_cell(np.array([x, y]))
    assert world.grid.data[row, col] == 0


def test_a_path_to_a_map_yaml_works_like_a_built_in_name(tmp_path: Path) -> None:
    by_name = load_world("office")
    by_path = load_world(str(by_name.yaml_path))
    assert by_path.spawn == by_name.spawn and np.array_equal(by_path.grid.data, by_name.grid.data)
    grid = ten_metre_plan()
    path = write_map(tmp_path / "flat.yaml", grid)  # a plain map: no spawn key
    world = load_world(path)
    row, col = grid.world_to_cell(np.array(world.spawn[:2]))
    assert world.name == "flat" and grid.data[row, col] == 0


def test_an_unknown_world_name_or_a_missing_file_lists_the_built_in_worlds(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown world 'ofice'; built-in worlds: loop, office, room"):
        load_world("ofice")
    with pytest.raises(ConfigError, match="world map not found: .*nowhere.yaml \\(built-in worlds: loop, office, room\\)"):
        load_world(tmp_path / "nowhere.yaml")


def test_a_malformed_yaml_names_the_file_and_the_problem(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: bad.pgm\nresolution: [0.05\n")
    with pytest.raises(ConfigError, match="bad.yaml: not valid YAML"):
        load_world(bad)
    bad.write_text("image: bad.pgm\norigin: [0, 0, 0]\n")
    with pytest.raises(ConfigError, match="missing key 'resolution'"):
        load_world(bad)
    path = write_map(tmp_path / "spawned.yaml", ten_metre_plan(), png=False)
    path.write_text(path.read_text() + "spawn: [-4.95, -4.95, 0]\n")  # inside the outer wall
    with pytest.raises(ConfigError, match="spawn .* is not on a free cell"):
        load_world(path)
    path.write_text(path.read_text().replace("spawn: [-4.95, -4.95, 0]", "spawn: [1, 2]"))
    with pytest.raises(ConfigError, match=r"spawn must be three finite numbers \[x, y, yaw\]"):
        load_world(path)


def test_a_missing_pgm_names_the_image(tmp_path: Path) -> None:
    path = write_map(tmp_path / "lonely.yaml", ten_metre_plan(), png=False)
    path.with_suffix(".pgm").unlink()
    with pytest.raises(ConfigError, match="image 'lonely.pgm' not found"):
        load_world(path)


def test_the_built_in_worlds_are_what_scripts_make_worlds_generates(tmp_path: Path) -> None:
    import importlib.util

    script = Path(__file__).resolve().parents[1] / "scripts" / "make_worlds.py"
    spec = importlib.util.spec_from_file_location("make_worlds", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    module.main(tmp_path)
    assert sorted(module.WORLDS) == builtin_worlds() == ["loop", "office", "room"]
    for name in builtin_worlds():
        fresh, stored = load_world(tmp_path / f"{name}.yaml"), load_world(name)
        assert np.array_equal(fresh.grid.data, stored.grid.data), f"{name}: run scripts/make_worlds.py"
        assert fresh.spawn == stored.spawn and fresh.grid.origin == stored.grid.origin
