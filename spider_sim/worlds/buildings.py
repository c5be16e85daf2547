"""Generated buildings for the SLAM stress suite: floor plans + spawn + a route, a pure function of a seed.

``generate(seed)`` draws one building of four kinds (``KINDS[seed % 4]``, sizes from the seed):

* ``ring``: a corridor ring around one block 20..60 m a side, with identical door niches repeated
  at an even spacing along both walls (look-alike places: the loop closer must not be fooled);
* ``blocks``: two blocks side by side (20..35 m each) with a shared middle corridor (a figure
  eight: two loops that share a corridor), the same repeated doors;
* ``corridor``: a long featureless corridor (40..60 m, 2 m wide) between two rooms, walked there
  and back (scan matching is degenerate along its axis; the rooms at the ends close the loop);
* ``hall``: a large hall (20..40 m) with a regular grid of square pillars, walked around inside.

Every route closes at least one loop (it comes back past its start). The plan is a GridMap in the
project's world format (walls 100, free space reachable from the spawn 0, the rest unknown -1;
0.05 m cells, origin at the lower-left corner of a 0.5 m margin), so ``write_world`` gives a map
YAML + PGM with ``spawn`` that spider_sim.worlds.world.load_world reads, and the raster is the ground
truth the SLAM map is scored against (spider.session.metrics.map_scores). Walls are axis-aligned boxes
(few MuJoCo geoms: pillars are square for that reason).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy import ndimage

from slam.map_io import GridMap, write_map

RES_M = 0.05
MARGIN_M = 0.5
WALL_M = 0.2
KINDS = ("ring", "blocks", "corridor", "hall")


@dataclass
class Building:
    """One generated building: its floor plan, start pose and the route that walks it."""

    name: str
    kind: str
    seed: int
    grid: GridMap  # ground truth raster (walls 100, reachable free 0, else -1)
    spawn: tuple[float, float, float]  # x [m], y [m], yaw [rad]
    route: np.ndarray  # (K, 2) waypoints [m], the first is the spawn position
    params: dict = field(default_factory=dict)  # the drawn sizes [m]

    @property
    def route_length_m(self) -> float:
        return float(np.sum(np.hypot(*np.diff(self.route, axis=0).T)))


class _Raster:
    """W x H m plan: True = wall; (x, y) [m] with (0, 0) at the building's lower-left corner."""

    def __init__(self, width_m: float, height_m: float) -> None:
        cols = math.ceil((width_m + 2 * MARGIN_M) / RES_M)
        rows = math.ceil((height_m + 2 * MARGIN_M) / RES_M)
        self.wall = np.zeros((rows, cols), dtype=bool)  # row 0 = lowest y

    @staticmethod
    def _cell(v: float) -> int:
        return math.floor((v + MARGIN_M) / RES_M + 0.5 + 1e-6)

    def box(self, x0: float, y0: float, x1: float, y1: float, value: bool = True) -> None:
        c = self._cell
        self.wall[c(min(y0, y1)):c(max(y0, y1)), c(min(x0, x1)):c(max(x0, x1))] = value

    def frame(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """The four walls (thickness WALL_M) of the rectangle [x0, x1] x [y0, y1], inside it."""
        t = WALL_M
        self.box(x0, y0, x1, y0 + t), self.box(x0, y1 - t, x1, y1), self.box(x0, y0, x0 + t, y1), self.box(x1 - t, y0, x1, y1)

    def doors(self, x0: float, y0: float, x1: float, y1: float, spacing_m: float, width_m: float, depth_m: float,
              outer: bool) -> None:
        """Identical door niches (width_m wide, depth_m deep) every spacing_m along the four sides of a rectangle.

        outer: the rectangle is a frame() of walls; each niche is cut through the wall and walled in
        outside it (in the margin). Else the rectangle is a solid block and the niche is a recess in it.
        """
        t, w2 = WALL_M, width_m / 2
        for lo, hi, horizontal in ((x0, x1, True), (y0, y1, False)):
            n = int((hi - lo - 2.0) // spacing_m)
            if n < 1:
                continue
            first = lo + (hi - lo - (n - 1) * spacing_m) / 2
            for k in range(n):
                c = first + k * spacing_m
                for edge, sign in (((y0, -1.0), (y1, 1.0)) if horizontal else ((x0, -1.0), (x1, 1.0))):
                    # along-wall span [c - w2, c + w2]; across: from the face outwards (outer) or inwards (block)
                    if outer:
                        cut = (edge, edge - sign * t)
                        back = (edge + sign * depth_m, edge + sign * (depth_m + t))
                        self._span(horizontal, c - w2, c + w2, *cut, False)
                        self._span(horizontal, c - w2 - t, c - w2, edge, edge + sign * (depth_m + t))
                        self._span(horizontal, c + w2, c + w2 + t, edge, edge + sign * (depth_m + t))
                        self._span(horizontal, c - w2 - t, c + w2 + t, *back)
                    else:
                        self._span(horizontal, c - w2, c + w2, edge, edge - sign * depth_m, False)

    def _span(self, horizontal: bool, a0: float, a1: float, b0: float, b1: float, value: bool = True) -> None:
        """box() with the along-wall coordinate a and the across coordinate b."""
        if horizontal:
            self.box(a0, b0, a1, b1, value)
        else:
            self.box(b0, a0, b1, a1, value)

    def grid(self, spawn_xy: tuple[float, float]) -> GridMap:
        labels, _ = ndimage.label(~self.wall)
        r, c = self._cell(spawn_xy[1] - RES_M / 2), self._cell(spawn_xy[0] - RES_M / 2)
        if self.wall[r, c]:
            raise ValueError(f"spawn {spawn_xy} is inside a wall")
        data = np.full(self.wall.shape, -1, dtype=np.int8)
        data[labels == labels[r, c]] = 0
        data[self.wall] = 100
        return GridMap(data=data, resolution=RES_M, origin=(-MARGIN_M, -MARGIN_M, 0.0))


def _lap(x0: float, y0: float, x1: float, y1: float, start_frac: float, laps: float) -> np.ndarray:
    """Waypoints of ``laps`` counter-clockwise laps of the rectangle, starting at start_frac of the west side."""
    west = np.array([x0, y0 + start_frac * (y1 - y0)])
    corners = [np.array(p) for p in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]  # CCW from the SW corner
    pts = [west]
    # CCW from the west side: down to SW, east to SE, up to NE, west to NW, down to the start again
    perimeter = 2 * ((x1 - x0) + (y1 - y0))
    todo = laps * perimeter
    cur = west
    i = 0
    while todo > 1e-9:
        nxt = corners[i % 4]
        d = float(np.hypot(*(nxt - cur)))
        if d >= todo:
            pts.append(cur + (nxt - cur) * (todo / d))
            break
        pts.append(nxt)
        todo -= d
        cur, i = nxt, i + 1
    return np.asarray(pts)


def _ring(rng: np.random.Generator) -> tuple[_Raster, np.ndarray, dict]:
    bw, bh = rng.uniform(20.0, 60.0, 2)
    cw = rng.uniform(1.6, 2.4)  # corridor width
    spacing, door_w = rng.uniform(4.0, 8.0), 0.9
    W, H = bw + 2 * (cw + WALL_M) + 0.8, bh + 2 * (cw + WALL_M) + 0.8  # 0.4 m of outer niche depth on each side
    p = _Raster(W, H)
    ox0, oy0, ox1, oy1 = 0.4, 0.4, W - 0.4, H - 0.4  # outer wall frame
    ix0, iy0, ix1, iy1 = ox0 + WALL_M + cw, oy0 + WALL_M + cw, ox1 - WALL_M - cw, oy1 - WALL_M - cw  # block frame
    p.frame(ox0, oy0, ox1, oy1)
    p.box(ix0, iy0, ix1, iy1)  # the block (solid)
    p.doors(ox0, oy0, ox1, oy1, spacing, door_w, 0.3, outer=True)
    p.doors(ix0, iy0, ix1, iy1, spacing, door_w, 0.3, outer=False)
    mid = WALL_M + cw / 2
    route = _lap(ox0 + mid, oy0 + mid, ox1 - mid, oy1 - mid, 0.5, 1.15)
    return p, route, {"block_m": [round(bw, 3), round(bh, 3)], "corridor_m": round(cw, 3), "door_spacing_m": round(spacing, 3)}


def _blocks(rng: np.random.Generator) -> tuple[_Raster, np.ndarray, dict]:
    bw1, bw2, bh = rng.uniform(20.0, 35.0, 3)
    cw = rng.uniform(1.6, 2.4)
    spacing, door_w = rng.uniform(4.0, 8.0), 0.9
    W, H = bw1 + bw2 + 3 * cw + 4 * WALL_M + 0.8, bh + 2 * cw + 2 * WALL_M + 0.8
    p = _Raster(W, H)
    ox0, oy0, ox1, oy1 = 0.4, 0.4, W - 0.4, H - 0.4
    p.frame(ox0, oy0, ox1, oy1)
    p.doors(ox0, oy0, ox1, oy1, spacing, door_w, 0.3, outer=True)
    y0, y1 = oy0 + WALL_M + cw, oy1 - WALL_M - cw
    a0 = ox0 + WALL_M + cw
    a1 = a0 + bw1
    b0 = a1 + cw
    b1 = b0 + bw2
    for x0, x1 in ((a0, a1), (b0, b1)):
        p.box(x0, y0, x1, y1)
        p.doors(x0, y0, x1, y1, spacing, door_w, 0.3, outer=False)
    mid = WALL_M + cw / 2
    xm = a1 + cw / 2  # middle corridor
    lx0, ly0, lx1, ly1 = ox0 + mid, oy0 + mid, ox1 - mid, oy1 - mid
    # around block A (west), through the middle corridor, around block B, back west along the south
    route = np.array([[lx0, (ly0 + ly1) / 2], [lx0, ly0], [xm, ly0], [xm, ly1], [lx0, ly1], [lx0, ly0], [lx1, ly0],
                      [lx1, ly1], [xm, ly1], [xm, ly0], [lx0, ly0], [lx0, (ly0 + ly1) / 2 + 4.0]])
    return p, route, {"blocks_m": [round(bw1, 3), round(bw2, 3), round(bh, 3)], "corridor_m": round(cw, 3),
                      "door_spacing_m": round(spacing, 3)}


def _corridor(rng: np.random.Generator) -> tuple[_Raster, np.ndarray, dict]:
    length = rng.uniform(40.0, 60.0)
    cw, room = 2.0, rng.uniform(4.0, 6.0)
    W, H = length + 2 * room, room
    p = _Raster(W, H)
    p.frame(0, 0, W, H)
    yc0, yc1 = (H - cw) / 2 - WALL_M, (H + cw) / 2 + WALL_M  # corridor walls, outside faces
    p.box(room, 0, W - room, yc0 + WALL_M)  # solid below the corridor
    p.box(room, yc1 - WALL_M, W - room, H)  # solid above
    # a few objects in the end rooms' corners (so the rooms are not symmetric)
    p.box(0.3, 0.3, 0.9, 0.9), p.box(W - 0.9, H - 0.9, W - 0.3, H - 0.3), p.box(W - room + 0.3, 0.3, W - room + 0.9, 0.8)
    yc, e = H / 2, 1.3  # the rooms are walked round 1.3 m from their walls
    route = np.array([[room / 2, yc], [W - e, yc], [W - e, H - e], [W - room + e, H - e], [W - room + e, e], [W - e, e],
                      [W - e, yc], [e, yc], [e, e], [room - e, e], [room - e, H - e], [e, H - e], [e, yc], [room / 2, yc]])
    return p, route, {"corridor_length_m": round(length, 3), "room_m": round(room, 3)}


def _hall(rng: np.random.Generator) -> tuple[_Raster, np.ndarray, dict]:
    hw, hh = rng.uniform(20.0, 40.0, 2)
    pitch = rng.uniform(4.0, 6.0)
    side = 0.4
    p = _Raster(hw, hh)
    p.frame(0, 0, hw, hh)
    xs = np.arange(pitch, hw - pitch / 2, pitch)
    ys = np.arange(pitch, hh - pitch / 2, pitch)
    for x in xs:
        for y in ys:
            p.box(x - side / 2, y - side / 2, x + side / 2, y + side / 2)
    # a lap round the outer lanes (each midway between a wall's face and the nearest row of pillars: the last
    # row can stand as close as half a pitch to the far wall), then a pass down the middle between two rows
    wx, ex = (WALL_M + xs[0] - side / 2) / 2, (xs[-1] + side / 2 + hw - WALL_M) / 2
    sy, ny = (WALL_M + ys[0] - side / 2) / 2, (ys[-1] + side / 2 + hh - WALL_M) / 2
    route = _lap(wx, sy, ex, ny, 0.5, 1.0)
    ym = (ys[len(ys) // 2 - 1] + ys[len(ys) // 2]) / 2 if len(ys) > 1 else (sy + ny) / 2
    gx1 = (xs[-2] + xs[-1]) / 2 if len(xs) > 1 else ex
    route = np.concatenate([route, [[wx, ym], [gx1, ym], [gx1, sy], [wx, sy], [wx, (sy + ny) / 2]]])
    return p, route, {"hall_m": [round(hw, 3), round(hh, 3)], "pillar_pitch_m": round(pitch, 3)}


_MAKERS = {"ring": _ring, "blocks": _blocks, "corridor": _corridor, "hall": _hall}


def generate(seed: int, kind: str | None = None) -> Building:
    """The building of ``seed`` (kind KINDS[seed % 4] unless given): same seed, same building."""
    kind = kind or KINDS[seed % len(KINDS)]
    if kind not in _MAKERS:
        raise ValueError(f"unknown building kind '{kind}'; choose one of: {', '.join(KINDS)}")
    rng = np.random.default_rng([seed, KINDS.index(kind)])
    raster, route, params = _MAKERS[kind](rng)
    return on_route(f"{kind}-{seed:03d}", kind, seed, raster, route, params)


def on_route(name: str, kind: str, seed: int, raster: _Raster, route: np.ndarray, params: dict) -> Building:
    """The Building of a drawn plan and its route: waypoints 1 cm apart at least, the spawn at the route's
    start facing its first leg (the one place every plan, ours and carmen_plans', is finished)."""
    route = _dedupe(route)
    d = route[1] - route[0]
    spawn = (float(route[0, 0]), float(route[0, 1]), float(math.atan2(d[1], d[0])))
    return Building(name=name, kind=kind, seed=seed, grid=raster.grid(spawn[:2]), spawn=spawn, route=route, params=params)


def ring_frame(block_w_m: float, block_h_m: float, corridor_m: float) -> tuple[_Raster, tuple, tuple]:
    """A corridor ring ``corridor_m`` wide round a block: the raster with its outer frame and the block drawn,
    and the two rectangles (x0, y0, x1, y1) [m] of the corridor's outer and inner wall faces' frames."""
    W, H = block_w_m + 2 * (corridor_m + WALL_M) + 0.8, block_h_m + 2 * (corridor_m + WALL_M) + 0.8
    p = _Raster(W, H)
    outer = (0.4, 0.4, W - 0.4, H - 0.4)
    inner = (outer[0] + WALL_M + corridor_m, outer[1] + WALL_M + corridor_m,
             outer[2] - WALL_M - corridor_m, outer[3] - WALL_M - corridor_m)
    p.frame(*outer)
    p.box(*inner)
    return p, outer, inner


def small_ring(seed: int = 0) -> Building:
    """A small ring (a 6 x 4 m block, 1.6 m corridor, doors every 3 m): the CI building (~25 m of route)."""
    rng = np.random.default_rng([seed, 99])
    bw, bh, cw, spacing = 6.0, 4.0, 1.6, 3.0
    p, (ox0, oy0, ox1, oy1), (ix0, iy0, ix1, iy1) = ring_frame(bw, bh, cw)
    p.doors(ox0, oy0, ox1, oy1, spacing, 0.9, 0.3, outer=True)
    mid = WALL_M + cw / 2
    route = _lap(ox0 + mid, oy0 + mid, ox1 - mid, oy1 - mid, float(rng.uniform(0.4, 0.6)), 1.1)
    return on_route(f"small-ring-{seed:03d}", "ring", seed, p, route,
                    {"block_m": [bw, bh], "corridor_m": cw, "door_spacing_m": spacing})


def small_corridor(length_m: float = 30.0, room_m: float = 4.0) -> Building:
    """A plain 2 m corridor between two rooms, walked once from one room's centre to the other's (the CI corridor).

    The corridor kind's shape (``_corridor``) without its return: in its middle stretch neither end
    is within the lidar's 12 m, so scan matching says nothing along the axis.
    """
    cw = 2.0
    W, H = length_m + 2 * room_m, room_m
    p = _Raster(W, H)
    p.frame(0, 0, W, H)
    p.box(room_m, 0, W - room_m, (H - cw) / 2)
    p.box(room_m, (H + cw) / 2, W - room_m, H)
    p.box(0.3, 0.3, 0.9, 0.9), p.box(W - 0.9, H - 0.9, W - 0.3, H - 0.3)
    route = np.array([[room_m / 2, H / 2], [W - room_m / 2, H / 2]])
    return on_route("small-corridor", "corridor", 0, p, route, {"corridor_length_m": length_m, "room_m": room_m})


def clip_route(route: np.ndarray, max_m: float) -> np.ndarray:
    """The first max_m metres of a route (waypoints (K, 2) [m])."""
    out, left = [route[0]], max_m
    for a, b in zip(route[:-1], route[1:]):
        d = float(np.hypot(*(b - a)))
        if d >= left:
            out.append(a + (b - a) * left / d)
            break
        out.append(b)
        left -= d
    return np.asarray(out)


def _dedupe(route: np.ndarray) -> np.ndarray:
    """Drop consecutive waypoints closer than 1 cm."""
    keep = np.concatenate([[True], np.hypot(*np.diff(route, axis=0).T) > 0.01])
    return np.asarray(route, dtype=float)[keep]


def write_world(building: Building, folder: str | Path) -> Path:
    """Write ``folder/NAME.yaml`` + ``.pgm`` (+ ``.png``) with ``spawn`` and ``route``; returns the YAML path."""
    yaml_path = write_map(Path(folder) / f"{building.name}.yaml", building.grid)
    meta = yaml.safe_load(yaml_path.read_text())
    meta["spawn"] = [round(v, 6) for v in building.spawn]
    meta["route"] = [[round(float(x), 4), round(float(y), 4)] for x, y in building.route]
    header = (f"# Generated building '{building.name}' (spider_sim.worlds.buildings.generate({building.seed}), kind {building.kind});"
              " spawn = [x m, y m, yaw rad], route = waypoints [m].\n")
    yaml_path.write_text(header + yaml.safe_dump(meta, sort_keys=False, default_flow_style=None))
    return yaml_path
