"""Floor plans like the CARMEN buildings we do not have, a pure function of a seed (carmen_stress's logs).

``plan(seed)`` draws one of four kinds (``KINDS[seed % 4]``):

* ``ring``: one corridor ring around a block 20..80 m a side, walked 1.1-1.25 laps (one loop that comes
  back with the odometry's drift of a whole lap);
* ``aces``: a 2 x 2 grid of blocks (15..35 m each) with corridors around and between them (the ACES
  building in Austin: long corridors round blocks), walked round the outside and then through the
  middle corridors, so corridors are passed two and three times from different directions;
* ``killian``: a large ring (block 50..80 m, 3-4 m wide hallways, as MIT's Killian Court), two laps;
* ``corridor``: a long corridor (60..100 m, 2 m wide) between two rooms, walked there and back (the
  corridor's axis is degenerate for scan matching while no end is in the 25 m the preset uses).

Walls carry door niches at a jittered spacing and a few cabinets (small boxes against the walls), so
places look alike without repeating exactly, as in real buildings. The plan is the stress suite's raster
(spider_sim.worlds.buildings: walls 100, reachable free 0, else -1; 0.05 m cells), the ground truth a map is
scored against; the route is waypoints along corridor centres.
"""

from __future__ import annotations

import numpy as np

from spider_sim.worlds.buildings import WALL_M, Building, _lap, _Raster, on_route, ring_frame

KINDS = ("ring", "aces", "killian", "corridor")


def _doors(p: _Raster, rng: np.random.Generator, x0: float, y0: float, x1: float, y1: float, spacing_m: float,
           outer: bool) -> None:
    """Door niches 0.9 m wide, 0.3 m deep along the rectangle's four sides, every spacing_m +- 30 % (jittered)."""
    t = WALL_M
    for lo, hi, horizontal in ((x0, x1, True), (y0, y1, False)):
        for edge, sign in (((y0, -1.0), (y1, 1.0)) if horizontal else ((x0, -1.0), (x1, 1.0))):
            c = lo + 1.5 + rng.uniform(0.0, spacing_m)
            while c < hi - 1.5:
                a0, a1 = c - 0.45, c + 0.45
                if outer:  # cut through the frame wall, walled in behind (in the margin)
                    p._span(horizontal, a0, a1, edge, edge - sign * t, False)
                    p._span(horizontal, a0 - t, a0, edge, edge + sign * (0.3 + t))
                    p._span(horizontal, a1, a1 + t, edge, edge + sign * (0.3 + t))
                    p._span(horizontal, a0 - t, a1 + t, edge + sign * 0.3, edge + sign * (0.3 + t))
                else:  # a recess in a solid block
                    p._span(horizontal, a0, a1, edge, edge - sign * 0.3, False)
                c += spacing_m * rng.uniform(0.7, 1.3)


def _cabinets(p: _Raster, rng: np.random.Generator, x0: float, y0: float, x1: float, y1: float, count: int,
              inward: bool) -> None:
    """``count`` boxes 0.4-1.2 m long, 0.2-0.35 m deep against the rectangle's sides (into the corridor)."""
    for _ in range(count):
        side = int(rng.integers(4))
        length, depth = rng.uniform(0.4, 1.2), rng.uniform(0.2, 0.35)
        horizontal = side < 2
        lo, hi = (x0, x1) if horizontal else (y0, y1)
        a = rng.uniform(lo + 2.0, max(hi - 2.0 - length, lo + 2.0))
        edge = (y0, y1, x0, x1)[side]
        sign = (-1.0, 1.0, -1.0, 1.0)[side] * (-1.0 if inward else 1.0)  # into the corridor
        p._span(horizontal, a, a + length, edge, edge + sign * depth)


def _ring_plan(rng: np.random.Generator, block_lo: float, block_hi: float, corridor: tuple[float, float],
               laps: tuple[float, float]) -> tuple[_Raster, np.ndarray, dict]:
    bw, bh = rng.uniform(block_lo, block_hi, 2)
    cw = rng.uniform(*corridor)
    p, (ox0, oy0, ox1, oy1), (ix0, iy0, ix1, iy1) = ring_frame(bw, bh, cw)
    spacing = rng.uniform(4.0, 9.0)
    _doors(p, rng, ox0, oy0, ox1, oy1, spacing, outer=True)
    _doors(p, rng, ix0, iy0, ix1, iy1, spacing, outer=False)
    n_cab = int((bw + bh) / 10)
    _cabinets(p, rng, ox0 + WALL_M, oy0 + WALL_M, ox1 - WALL_M, oy1 - WALL_M, n_cab, inward=True)
    _cabinets(p, rng, ix0, iy0, ix1, iy1, n_cab, inward=False)
    mid = WALL_M + cw / 2
    route = _lap(ox0 + mid, oy0 + mid, ox1 - mid, oy1 - mid, float(rng.uniform(0.3, 0.7)), float(rng.uniform(*laps)))
    return p, route, {"block_m": [round(bw, 2), round(bh, 2)], "corridor_m": round(cw, 2), "door_spacing_m": round(spacing, 2)}


def _ring(rng: np.random.Generator) -> tuple[_Raster, np.ndarray, dict]:
    return _ring_plan(rng, 20.0, 80.0, (1.8, 2.6), (1.1, 1.25))


def _killian(rng: np.random.Generator) -> tuple[_Raster, np.ndarray, dict]:
    return _ring_plan(rng, 50.0, 80.0, (3.0, 4.0), (2.0, 2.1))


def _aces(rng: np.random.Generator) -> tuple[_Raster, np.ndarray, dict]:
    """2 x 2 blocks; corridor centre lines x = X0 < X1 < X2, y = Y0 < Y1 < Y2 (a '#' with a frame)."""
    bx, by = rng.uniform(15.0, 35.0, 2), rng.uniform(15.0, 30.0, 2)
    cw = rng.uniform(1.8, 2.6)
    W, H = bx.sum() + 3 * cw + 2 * WALL_M + 0.8, by.sum() + 3 * cw + 2 * WALL_M + 0.8
    p = _Raster(W, H)
    ox0, oy0, ox1, oy1 = 0.4, 0.4, W - 0.4, H - 0.4
    p.frame(ox0, oy0, ox1, oy1)
    spacing = rng.uniform(4.0, 9.0)
    _doors(p, rng, ox0, oy0, ox1, oy1, spacing, outer=True)
    _cabinets(p, rng, ox0 + WALL_M, oy0 + WALL_M, ox1 - WALL_M, oy1 - WALL_M, int((W + H) / 10), inward=True)
    xs0 = ox0 + WALL_M + cw
    ys0 = oy0 + WALL_M + cw
    blocks_x = [(xs0, xs0 + bx[0]), (xs0 + bx[0] + cw, xs0 + bx[0] + cw + bx[1])]
    blocks_y = [(ys0, ys0 + by[0]), (ys0 + by[0] + cw, ys0 + by[0] + cw + by[1])]
    for x0, x1 in blocks_x:
        for y0, y1 in blocks_y:
            p.box(x0, y0, x1, y1)
            _doors(p, rng, x0, y0, x1, y1, spacing, outer=False)
            _cabinets(p, rng, x0, y0, x1, y1, 2, inward=False)
    X = [ox0 + WALL_M + cw / 2, blocks_x[0][1] + cw / 2, ox1 - WALL_M - cw / 2]
    Y = [oy0 + WALL_M + cw / 2, blocks_y[0][1] + cw / 2, oy1 - WALL_M - cw / 2]
    ym = (Y[0] + Y[1]) / 2  # the start: the west corridor between the south and the middle one
    lattice = [(0, ym), (0, 0), (2, 0), (2, 2), (0, 2), (0, 1),  # the outer ring, less the stretch to the start
               (1, 1), (1, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2), (0, ym - 3.0)]  # the cross, past known corridors
    route = np.array([[X[i], j if isinstance(j, float) else Y[j]] for i, j in lattice])
    return p, route, {"blocks_x_m": [round(v, 2) for v in bx], "blocks_y_m": [round(v, 2) for v in by],
                      "corridor_m": round(cw, 2), "door_spacing_m": round(spacing, 2)}


def _corridor(rng: np.random.Generator) -> tuple[_Raster, np.ndarray, dict]:
    length, cw, room = rng.uniform(60.0, 100.0), 2.0, rng.uniform(5.0, 8.0)
    W, H = length + 2 * room, room
    p = _Raster(W, H)
    p.frame(0, 0, W, H)
    y0, y1 = (H - cw) / 2, (H + cw) / 2  # the corridor's free band
    p.box(room, 0, W - room, y0)
    p.box(room, y1, W - room, H)
    spacing = rng.uniform(6.0, 12.0)
    # sparse door recesses on both corridor walls (few: long stretches see nothing along the axis)
    for edge, sign in ((y0, -1.0), (y1, 1.0)):
        c = room + 3.0 + rng.uniform(0, spacing)
        while c < W - room - 3.0:
            p.box(c - 0.45, edge, c + 0.45, edge + sign * 0.3, False)
            c += spacing * rng.uniform(0.6, 1.4)
    p.box(0.3, 0.3, 1.0, 1.1), p.box(W - 1.1, H - 1.0, W - 0.3, H - 0.3), p.box(W - room + 0.3, 0.3, W - room + 1.2, 0.9)
    p.box(0.3, H - 1.4, 0.8, H - 0.3)
    yc, e = H / 2, 1.5
    route = np.array([[room / 2, yc], [W - e, yc], [W - e, H - e], [W - room + e, H - e], [W - room + e, e], [W - e, e],
                      [W - e, yc], [e, yc], [e, e], [room - e, e], [room - e, H - e], [e, H - e], [e, yc], [room / 2 + 1.0, yc]])
    return p, route, {"corridor_length_m": round(length, 2), "room_m": round(room, 2), "door_spacing_m": round(spacing, 2)}


_MAKERS = {"ring": _ring, "aces": _aces, "killian": _killian, "corridor": _corridor}


def plan(seed: int, kind: str | None = None) -> Building:
    """The building of ``seed`` (kind KINDS[seed % 4] unless given): same seed, same building."""
    kind = kind or KINDS[seed % len(KINDS)]
    if kind not in _MAKERS:
        raise ValueError(f"unknown CARMEN building kind '{kind}'; choose one of: {', '.join(KINDS)}")
    rng = np.random.default_rng([seed, 7, KINDS.index(kind)])
    raster, route, params = _MAKERS[kind](rng)
    return on_route(f"carmen-{kind}-{seed:03d}", kind, seed, raster, route, params)


def small_ring(block_m: tuple[float, float] = (20.0, 12.0), corridor_m: float = 2.2, seed: int = 0) -> Building:
    """A small ring (the CI building): ring plan with fixed block size, 1.15 laps (~75 m of route)."""
    rng = np.random.default_rng([seed, 7, 99])
    bw, bh = block_m
    cw = corridor_m
    p, (ox0, oy0, ox1, oy1), (ix0, iy0, ix1, iy1) = ring_frame(bw, bh, cw)
    _doors(p, rng, ox0, oy0, ox1, oy1, 5.0, outer=True)
    _doors(p, rng, ix0, iy0, ix1, iy1, 5.0, outer=False)
    _cabinets(p, rng, ix0, iy0, ix1, iy1, 3, inward=False)
    mid = WALL_M + cw / 2
    route = _lap(ox0 + mid, oy0 + mid, ox1 - mid, oy1 - mid, 0.5, 1.15)
    return on_route(f"carmen-small-ring-{seed:03d}", "ring", seed, p, route, {"block_m": [bw, bh], "corridor_m": cw})
