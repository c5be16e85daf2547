"""Global planner: A* over the 8-connected costmap (numba), then a line-of-sight smoothed path.

Step cost: the step's length [m] times (1 + cost_weight * cost / 252) of the cell stepped into,
so the search trades length against clearance as NavFn/Smac do with their cost factor; the
octile distance is an admissible heuristic (the multiplier is >= 1), so the path is optimal for
that cost. Inscribed (253) and lethal (254) cells are walls; unknown (255) is a wall unless
``allow_unknown`` (Nav2's NavFn/Smac default: goals on a map still being made, and exploration).
An allowed unknown cell costs ``unknown_multiplier`` times what a known free cell at the same
distance from the nearest known wall costs, and is a wall within the robot's radius of one: a
path through unknown space keeps the clearance a known path keeps. Diagonal steps may not cut a
wall's corner.

A goal outside the map, inside an obstacle or unreachable is rejected with a reason; like NavFn's
``tolerance`` the nearest reachable cell is offered (and used when it is within ``tolerance_m``).
Reasons: ``goal_in_obstacle`` (the goal cell is lethal or inscribed, also an unknown cell within the
robot's radius of a known wall), ``goal_in_unknown`` (unknown and not ``allow_unknown``),
``outside_map``, ``unreachable`` (walls close every way), ``start_outside_map``, ``start_in_obstacle``.
Written in numba because a binary-heap A* in Python is ~100x slower: a 40 x 40 m map at 5 cm is
640 000 cells, and scipy's csgraph Dijkstra has no heuristic and needs the graph built first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from nav.costmap import INSCRIBED, LETHAL, MAX_INFLATED, UNKNOWN, Costmap, cost_from_distance

SQRT2 = math.sqrt(2.0)
# Tie-breaking: among cells of equal f, expand the one nearer the goal first. Without it A* expands
# every cell of equal f in open space (most of an office: cost 0 away from the walls). The path's
# cost stays within a factor (1 + TIE_BREAK) of the optimum.
TIE_BREAK = 1e-6
DR = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)
DC = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)


@dataclass(frozen=True)
class PlannerConfig:
    cost_weight: float = 3.0  # how much an inflated cell's cost lengthens a step (0: shortest path)
    unknown_multiplier: float = 1.5  # step multiplier in unknown cells when they are allowed
    allow_unknown: bool = False  # Nav2 NavFn's allow_unknown (the navigator: True on a live map and exploring, False on a saved map)
    tolerance_m: float = 0.0  # NavFn's tolerance: plan to the nearest reachable cell within this of the goal
    escape_m: float = 0.35  # the start may lie in the inscribed zone: cells within this of it are passable
    smooth: bool = True
    downsampling_factor: int = 0  # Nav2 Smac's: search on the costmap max-pooled by this (0: automatic, 1: never)
    downsample_above_cells: int = 250_000  # automatic: 2x on maps larger than this (a 25 x 25 m map at 5 cm)
    spacing_m: float = 0.05  # waypoint spacing of the returned path


@dataclass
class Plan:
    """What plan() returns. ``ok``: a path to the goal (or to the accepted nearest point)."""

    ok: bool
    path: np.ndarray  # (N, 2) world [m], start to goal; empty when not ok
    reason: str = ""  # why not ok: outside_map, start_outside_map, start_in_obstacle, goal_in_obstacle, unreachable
    nearest: np.ndarray | None = None  # (2,) nearest reachable point to the goal [m] (offered)
    length_m: float = 0.0
    cost: float = 0.0  # A* cost of the cell path
    expanded: int = 0
    clearance_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (N,) distance to the nearest obstacle per waypoint
    goal_used: np.ndarray | None = None  # (2,) the goal actually planned to


def step_multipliers(cost: np.ndarray, allow_unknown: bool, cost_weight: float, unknown_mult: float,
                     unknown_cost: np.ndarray | None = None) -> np.ndarray:
    """Per-cell step multiplier (H, W) float32: 1 + cost_weight * cost / 252, or -1 (a wall).

    Allowed unknown cells: ``unknown_mult`` times the multiplier of ``unknown_cost`` (H, W) uint8, the
    inflated cost the cell would have if it were free (253: a wall); without it, ``unknown_mult``."""
    m = (1.0 + cost_weight * cost.astype(np.float32) / MAX_INFLATED).astype(np.float32)
    m[cost >= INSCRIBED] = -1.0
    unknown = cost == UNKNOWN
    if not allow_unknown:
        m[unknown] = -1.0
    elif unknown_cost is None:
        m[unknown] = unknown_mult
    else:
        uc = unknown_cost[unknown]
        m[unknown] = np.where(uc >= INSCRIBED, -1.0, unknown_mult * (1.0 + cost_weight * uc.astype(np.float32) / MAX_INFLATED))
    return m


def unknown_costs(costmap: Costmap) -> np.ndarray:
    """(H, W) uint8: the inflated cost every cell would have if it were free (known walls only), cached per version.

    What an allowed unknown cell costs (and whether it is within the robot's radius of a known wall)."""
    cache = getattr(costmap, "_unknown_cache", None)
    if cache is not None and cache[0] == costmap.version:
        return cache[1]
    res = getattr(costmap, "dist_resolution", 0.0) or costmap.resolution
    none = np.zeros(costmap.cost.shape, bool)
    uc = cost_from_distance(costmap.dist_m, costmap.cfg, res, none, none)
    uc[costmap.cost == LETHAL] = LETHAL
    costmap._unknown_cache = (costmap.version, uc)
    return uc


def effective_costs(costmap: Costmap, allow_unknown: bool) -> np.ndarray:
    """The costs a path is checked against: unknown cells (when allowed) at their ``unknown_costs``."""
    if not allow_unknown:
        return costmap.cost
    unknown = costmap.cost == UNKNOWN
    if not unknown.any():
        return costmap.cost
    out = costmap.cost.copy()
    out[unknown] = unknown_costs(costmap)[unknown]
    return out


def _multipliers_of(costmap: Costmap, cfg: "PlannerConfig") -> np.ndarray:
    """``step_multipliers`` of the costmap's current costs, cached per costmap version and planner settings."""
    key = (costmap.version, cfg.allow_unknown, cfg.cost_weight, cfg.unknown_multiplier)
    cache = getattr(costmap, "_mult_cache", None)
    if cache is None or cache[0] != key:
        uc = unknown_costs(costmap) if cfg.allow_unknown else None
        cache = (key, step_multipliers(costmap.cost, cfg.allow_unknown, cfg.cost_weight, cfg.unknown_multiplier, uc))
        costmap._mult_cache = cache
    return cache[1]


def _with_escape(mult: np.ndarray, cost: np.ndarray, sr: int, sc: int, escape_cells: int, cost_weight: float,
                 allow_unknown: bool = False) -> np.ndarray:
    """The inscribed cells (and allowed unknown cells walled by a near wall) within ``escape_cells`` of the
    start become passable (the robot may start near a wall)."""
    r0, r1 = max(sr - escape_cells, 0), sr + escape_cells + 1
    c0, c1 = max(sc - escape_cells, 0), sc + escape_cells + 1
    win = cost[r0:r1, c0:c1]
    near = (win == INSCRIBED) | ((win == UNKNOWN) & (mult[r0:r1, c0:c1] < 0) if allow_unknown else False)
    if not near.any():
        return mult
    mult = mult.copy()
    mult[r0:r1, c0:c1][near] = 1.0 + cost_weight
    return mult


@numba.njit(cache=True, nogil=True)
def _search(mult, sr, sc, gr, gc, use_heuristic):
    """A* (Dijkstra when gr < 0 or not use_heuristic) over step multipliers (H, W) (< 0: wall)
    -> (g (H*W) float64 in cells, parent (H*W) int32, found, expanded).

    A binary heap of (f, cell) with lazy deletion; the heap grows by doubling.
    """
    h, w = mult.shape
    n = h * w
    flat = mult.ravel()
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int32)
    closed = np.zeros(n, dtype=np.bool_)
    cap = 4096
    hf = np.empty(cap)
    hi = np.empty(cap, dtype=np.int32)
    s = sr * w + sc
    g[s] = 0.0
    hf[0] = 0.0
    hi[0] = s
    size = 1
    goal = gr * w + gc if gr >= 0 else -1
    expanded = 0
    found = False
    while size > 0:
        cur = hi[0]
        size -= 1
        if size > 0:  # sift the last element down from the root
            lf, li = hf[size], hi[size]
            k = 0
            while True:
                a = 2 * k + 1
                if a >= size:
                    break
                b = a + 1
                if b < size and hf[b] < hf[a]:
                    a = b
                if hf[a] < lf:
                    hf[k] = hf[a]
                    hi[k] = hi[a]
                    k = a
                else:
                    break
            hf[k] = lf
            hi[k] = li
        if closed[cur]:
            continue
        closed[cur] = True
        expanded += 1
        if cur == goal:
            found = True
            break
        r = cur // w
        c = cur - r * w
        gcur = g[cur]
        for d in range(8):
            rr = r + DR[d]
            cc = c + DC[d]
            if rr < 0 or rr >= h or cc < 0 or cc >= w:
                continue
            nb = rr * w + cc
            if closed[nb]:
                continue
            m = flat[nb]
            if m < 0:
                continue
            if DR[d] != 0 and DC[d] != 0:
                if flat[r * w + cc] < 0 or flat[rr * w + c] < 0:  # no corner cutting
                    continue
                ng = gcur + SQRT2 * m
            else:
                ng = gcur + m
            if ng < g[nb]:
                g[nb] = ng
                parent[nb] = cur
                fv = ng
                if goal >= 0 and use_heuristic:
                    dr_ = abs(rr - gr)
                    dc_ = abs(cc - gc)
                    hv = (dr_ + dc_) + (SQRT2 - 2.0) * min(dr_, dc_)
                    fv += hv * (1.0 + TIE_BREAK)  # equal f: the cell nearer the goal first
                if size >= cap:
                    cap *= 2
                    nf = np.empty(cap)
                    ni = np.empty(cap, dtype=np.int32)
                    nf[:size] = hf[:size]
                    ni[:size] = hi[:size]
                    hf = nf
                    hi = ni
                k = size
                size += 1
                while k > 0:  # sift up
                    p = (k - 1) // 2
                    if hf[p] <= fv:
                        break
                    hf[k] = hf[p]
                    hi[k] = hi[p]
                    k = p
                hf[k] = fv
                hi[k] = nb
    return g, parent, found, expanded


@numba.njit(cache=True, nogil=True)
def _line_ok(cost, r0, c0, r1, c1, limit, allow_unknown):
    """Every cell a straight line from (r0, c0) to (r1, c1) touches has cost <= limit (supercover walk)."""
    dr, dc = r1 - r0, c1 - c0
    n = max(abs(dr), abs(dc)) * 3 + 1
    for i in range(n + 1):
        t = i / n
        r = int(math.floor(r0 + 0.5 + dr * t))
        c = int(math.floor(c0 + 0.5 + dc * t))
        v = cost[r, c]
        if v == UNKNOWN:
            if not allow_unknown:
                return False
            continue
        if v > limit:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _shortcut(cost, rows, cols, allow_unknown, slack, max_jump):
    """Greedy string pulling: from each kept cell, jump to the farthest later cell in line of sight whose
    line never crosses a cell costlier than the costliest cell of the path it replaces (+ slack).
    A segment spans at most ``max_jump`` path cells (bounds the work on long straight stretches)."""
    n = rows.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    keep[n - 1] = True
    i = 0
    while i < n - 1:
        best = i + 1
        worst = 0
        for j in range(i + 1, min(n, i + 1 + max_jump)):
            v = cost[rows[j], cols[j]]
            if v != UNKNOWN and v > worst:
                worst = v
            limit = INSCRIBED if worst >= INSCRIBED else min(worst + slack, MAX_INFLATED)  # >= INSCRIBED: the start's escape zone
            if _line_ok(cost, rows[i], cols[i], rows[j], cols[j], limit, allow_unknown):
                best = j
            elif j - best > 40:
                break
        keep[best] = True
        i = best
    return keep


def _cells_of(parent: np.ndarray, goal: int, w: int) -> np.ndarray:
    out = []
    cur = goal
    while cur >= 0:
        out.append(cur)
        cur = parent[cur]
    idx = np.asarray(out[::-1], dtype=np.int64)
    return np.stack([idx // w, idx % w], axis=1)


def densify(points: np.ndarray, spacing_m: float) -> np.ndarray:
    """Polyline (N, 2) resampled at ``spacing_m`` along its length (ends kept)."""
    pts = np.asarray(points, dtype=float)
    if len(pts) < 2:
        return pts.copy()
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return pts[:1].copy()
    t = np.linspace(0.0, s[-1], max(int(np.ceil(s[-1] / spacing_m)), 1) + 1)
    return np.stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])], axis=1)


def path_length(path: np.ndarray) -> float:
    p = np.asarray(path, dtype=float)
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0


def distance_field(costmap: Costmap, start_xy, cfg: PlannerConfig | None = None) -> np.ndarray:
    """Dijkstra from the start over the costmap: cost-to-reach (H, W) [m-equivalent], inf where unreachable."""
    cfg = cfg or PlannerConfig()
    rc = costmap.world_to_cell(np.asarray(start_xy, dtype=float)[:2])
    if not costmap.inside(rc):
        return np.full(costmap.shape, np.inf)
    mult = _with_escape(_multipliers_of(costmap, cfg), costmap.cost,
                        int(rc[0]), int(rc[1]), int(round(cfg.escape_m / costmap.resolution)), cfg.cost_weight, cfg.allow_unknown)
    g, _, _, _ = _search(mult, int(rc[0]), int(rc[1]), -1, -1, False)
    return g.reshape(costmap.shape) * costmap.resolution


def coarse_costmap(costmap: Costmap, factor: int) -> Costmap:
    """The costmap max-pooled by ``factor`` (Nav2 Smac's downsample_costmap): a coarse cell is as costly as
    its costliest fine cell, so a coarse path only crosses fine cells that are passable. A wall (inscribed
    or lethal) in a coarse cell outranks unknown in it (unknown is 255, above lethal: a plain max would make a
    wall with unknown space behind it passable). Distances are min-pooled. Cached per version."""
    cache = getattr(costmap, "_coarse_cache", None)
    if cache is not None and cache[0] == (costmap.version, factor):
        return cache[1]
    h, w = costmap.shape
    H, W = -(-h // factor), -(-w // factor)
    pad = np.full((H * factor, W * factor), UNKNOWN, dtype=np.uint8)
    pad[:h, :w] = costmap.cost
    dist = np.zeros((H * factor, W * factor), np.float32)
    dist[:h, :w] = costmap.dist_m
    blocks = pad.reshape(H, factor, W, factor)
    known = np.where(blocks == UNKNOWN, 0, blocks).max(axis=(1, 3)).astype(np.uint8)
    any_unknown = (blocks == UNKNOWN).any(axis=(1, 3))
    coarse = Costmap(costmap.cfg)
    coarse.resolution, coarse.origin = costmap.resolution * factor, costmap.origin.copy()
    coarse.cost = np.where((known < INSCRIBED) & any_unknown, UNKNOWN, known).astype(np.uint8)
    coarse.dist_m = dist.reshape(H, factor, W, factor).min(axis=(1, 3))
    coarse.dist_resolution = costmap.resolution  # the distances are the fine grid's
    coarse.version = costmap.version
    costmap._coarse_cache = ((costmap.version, factor), coarse)
    return coarse


def plan(costmap: Costmap, start_xy, goal_xy, cfg: PlannerConfig | None = None) -> Plan:
    """A path from ``start_xy`` to ``goal_xy`` (world [m]) on the costmap, or a reason and the nearest reachable point.

    Maps larger than ``cfg.downsample_above_cells`` are searched on the costmap max-pooled 2x (10 cm
    cells for a 5 cm map: a quarter of the cells) and the path is smoothed on the full costmap; a goal or
    start that only the full resolution can reach falls back to it.
    """
    cfg = cfg or PlannerConfig()
    start_xy, goal_xy = np.asarray(start_xy, dtype=float)[:2], np.asarray(goal_xy, dtype=float)[:2]
    empty = np.zeros((0, 2))
    if costmap.cost.size == 0:
        return Plan(False, empty, "no_map")
    s, gcell = costmap.world_to_cell(start_xy), costmap.world_to_cell(goal_xy)
    if not costmap.inside(s):
        return Plan(False, empty, "start_outside_map")
    cost = costmap.cost
    if cost[s[0], s[1]] == LETHAL:
        return Plan(False, empty, "start_in_obstacle")
    factor = cfg.downsampling_factor if cfg.downsampling_factor else (2 if cost.size > cfg.downsample_above_cells else 1)
    if factor > 1:
        res = _plan_on(coarse_costmap(costmap, factor), costmap, factor, start_xy, goal_xy, cfg)
        if res.ok or res.reason not in ("unreachable", "goal_in_obstacle", "goal_in_unknown"):
            return res
    return _plan_on(costmap, costmap, 1, start_xy, goal_xy, cfg)


def _plan_on(search: Costmap, fine: Costmap, factor: int, start_xy: np.ndarray, goal_xy: np.ndarray, cfg: PlannerConfig) -> Plan:
    """A* on ``search`` (the costmap or its coarse copy), the path finished on ``fine``."""
    empty = np.zeros((0, 2))
    s, gcell = search.world_to_cell(start_xy), search.world_to_cell(goal_xy)
    cost = search.cost
    escape = int(round(cfg.escape_m / search.resolution))
    mult = _with_escape(_multipliers_of(search, cfg), cost, int(s[0]), int(s[1]), escape, cfg.cost_weight, cfg.allow_unknown)
    goal_inside = bool(search.inside(gcell))
    goal_ok = goal_inside and mult[gcell[0], gcell[1]] >= 0
    w = search.shape[1]
    if goal_ok:
        g, parent, found, expanded = _search(mult, int(s[0]), int(s[1]), int(gcell[0]), int(gcell[1]), True)
        if found:
            gi = int(gcell[0]) * w + int(gcell[1])
            return _finish(fine, cfg, _fine_cells(parent, gi, w, factor, fine.shape), float(g[gi]) * factor, expanded, start_xy, goal_xy)
        reason = "unreachable"
    else:
        fc = fine.world_to_cell(goal_xy)
        reason = ("outside_map" if not fine.inside(fc) else
                  "goal_in_unknown" if fine.cost[fc[0], fc[1]] == UNKNOWN and not cfg.allow_unknown else "goal_in_obstacle")
        g, parent, _, expanded = _search(mult, int(s[0]), int(s[1]), -1, -1, False)
    # nearest reachable cell to the goal (NavFn's tolerance)
    reach = np.flatnonzero(np.isfinite(g))
    centres = search.cell_to_world(np.stack([reach // w, reach % w], axis=1))
    d = np.hypot(*(centres - goal_xy).T)
    k = int(np.argmin(d))
    nearest = centres[k]
    if cfg.tolerance_m > 0 and d[k] <= cfg.tolerance_m:
        res = _finish(fine, cfg, _fine_cells(parent, int(reach[k]), w, factor, fine.shape), float(g[reach[k]]) * factor, expanded,
                      start_xy, nearest)
        res.nearest = nearest
        return res
    return Plan(False, empty, reason, nearest=nearest, expanded=expanded)


def _fine_cells(parent: np.ndarray, goal_idx: int, w: int, factor: int, fine_shape: tuple[int, int]) -> np.ndarray:
    """The cell path on the fine grid: each coarse cell's centre cell (passable: max pooling)."""
    cells = _cells_of(parent, goal_idx, w)
    if factor == 1:
        return cells
    return np.minimum(cells * factor + factor // 2, np.array(fine_shape) - 1)


def _finish(costmap: Costmap, cfg: PlannerConfig, cells: np.ndarray, g_goal: float, expanded: int, start_xy, goal_xy) -> Plan:
    if cfg.smooth and len(cells) > 2:
        keep = _shortcut(effective_costs(costmap, cfg.allow_unknown), cells[:, 0].copy(), cells[:, 1].copy(), cfg.allow_unknown, 10, 120)
        cells = cells[keep]
    pts = costmap.cell_to_world(cells)
    pts[0] = start_xy
    pts[-1] = goal_xy if len(pts) > 1 else pts[-1]
    if len(pts) == 1:
        pts = np.stack([start_xy, goal_xy])
    path = densify(pts, cfg.spacing_m)
    return Plan(True, path, "", length_m=path_length(path), cost=g_goal * costmap.resolution, expanded=expanded,
                clearance_m=costmap.clearance_at(path), goal_used=np.asarray(goal_xy, float))
