"""Navigation scenarios: a world walked through random goals, or explored; one dict of results each.

Shared by ``spider eval`` (many scenarios on Ray) and scripts/bench_nav.py. Worlds by name: the
built-in ones (room, office, loop) and ``genN``: a generated office-like world (seed N,
spider_sim/worlds/floorplan.py). Progress lines go to stderr.
"""

from __future__ import annotations

import sys

import numpy as np


def world_by_name(name: str):
    from spider_sim.worlds.floorplan import generated_world
    from spider_sim.worlds.world import load_world

    if name.startswith("gen"):
        seed = int(name[3:] or 0)  # genN: a generated office, seed N
        return generated_world(name, width_m=18.0, height_m=11.0, rooms_x=4, seed=seed)
    return load_world(name)


def true_costmap(world, cfg):
    from nav.costmap import Costmap

    cm = Costmap(cfg)
    g = world.grid
    cm.update_map(g.data, g.resolution, g.origin)
    return cm


def random_goals(world, n: int, seed: int, cfg, start_xy, min_dist_m: float = 3.0) -> list[tuple[float, float]]:
    """``n`` goals on free cells reachable in sequence from ``start_xy``, each >= min_dist_m (straight line) from the last."""
    from nav.planner import PlannerConfig, distance_field

    cm = true_costmap(world, cfg)
    rng = np.random.default_rng(seed)
    goals, here = [], np.asarray(start_xy, float)
    field = distance_field(cm, here, PlannerConfig(cost_weight=0.0))
    ok = np.isfinite(field) & (cm.cost < 128)  # well clear of walls
    cells = np.argwhere(ok)
    for _ in range(n):
        for _try in range(200):
            rc = cells[rng.integers(len(cells))]
            xy = cm.cell_to_world(rc)
            if np.hypot(*(xy - here)) >= min_dist_m:
                break
        goals.append((float(xy[0]), float(xy[1])))
        here = xy
    return goals


def goto_scenario(name: str, n_goals: int, seed: int, min_dist_m: float = 3.0, static_map: bool = True) -> list[dict]:
    """One sim session in world ``name`` walking ``n_goals`` random goals in a row.

    ``static_map``: plan on the world's floor plan as a saved map (``--nav-map``); False: on the live SLAM
    map only, the world never mapped before (the run starts with an empty map: the first goals lie in
    unknown space). The shortest path each goal is scored against is planned on the true map either way."""
    from spider.runtime.vocabulary import Goal
    from nav.planner import PlannerConfig, plan
    from spider_eval.harness import NavHarness

    world = world_by_name(name)
    h = NavHarness(world, seed=seed, static_map=static_map, map_period_s=2.0)
    cfg = h.nav.cfg.costmap
    top = h.nav.controller.max_speed
    cm = true_costmap(world, cfg)
    goals = random_goals(world, n_goals, seed, cfg, world.spawn[:2], min_dist_m)
    h.run(0.5)
    out = []
    for gx, gy in goals:
        start = np.asarray(h.robot.true_pose())[:2]
        best = plan(cm, start, (gx, gy), PlannerConfig(cost_weight=0.0))
        n0, c0, t0 = len(h.record.truth), h.record.collisions, h.record.t[-1]
        h.nav.handle(Goal(gx, gy))
        h.run(max(120.0, 6.0 * best.length_m / top), until=lambda hh: not hh.nav.active)
        if h.nav.active:  # over time: cancel and count as failed
            from spider.runtime.vocabulary import CancelGoal

            h.nav.handle(CancelGoal())
            h.run(1.0)
        rec = h.nav.goals[-1]
        tr = np.asarray(h.record.truth[n0 - 1:])
        walked = float(np.hypot(*np.diff(tr[:, :2], axis=0).T).sum())
        end_err = float(np.hypot(tr[-1, 0] - gx, tr[-1, 1] - gy))
        out.append({
            "world": name, "map": "saved" if static_map else "live", "goal": [gx, gy], "start": start.tolist(),
            "status": rec["status"], "reason": rec["reason"],
            "success": rec["status"] == "succeeded" and end_err < 0.25, "end_error_m": end_err,
            "time_s": h.record.t[-1] - t0, "walked_m": walked, "shortest_m": best.length_m if best.ok else None,
            "path_ratio": walked / best.length_m if best.ok and best.length_m > 0 else None,
            "time_ratio": (h.record.t[-1] - t0) / (best.length_m / top) if best.ok and best.length_m > 0 else None,
            "collisions": h.record.collisions - c0,
        })
        print(f"[goals{'' if static_map else ' live'}] {name} -> ({gx:.1f}, {gy:.1f}) {rec['status']} {rec['reason']} walked {walked:.1f} m "
              f"best {best.length_m:.1f} m in {h.record.t[-1] - t0:.0f} s", file=sys.stderr)
        if out[-1]["collisions"]:
            print(f"[goals] collisions: {sorted(h.record.collision_pairs)}", file=sys.stderr)
    out_min = h.record.min_clearance_m
    h.close()
    for o in out:
        o["world_min_clearance_m"] = out_min
    return out


def parse_rule(spec: str) -> tuple[str, dict]:
    """``RULE[:KEY=VALUE,...]`` -> (rule, ExplorerConfig overrides), e.g. ``gain:sensor_range_m=5,hysteresis=2``."""
    from dataclasses import fields

    from nav.explorer import ExplorerConfig

    rule, _, rest = spec.partition(":")
    types = {f.name: f.type for f in fields(ExplorerConfig)}
    out: dict = {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        if key not in types:
            raise ValueError(f"unknown explorer setting '{key}' in '{spec}'; choose from {', '.join(sorted(types))}")
        t = str(types[key])
        out[key] = (value.lower() in ("1", "true", "yes")) if t.startswith("bool") else (None if value == "None" else
                                                                                          (int(value) if t.startswith("int") else float(value)))
    return rule, out


def explore_scenario(rule: str, limit_s: float, world_name: str = "office", seed: int = 0, save: str | None = None,
                     finish_s: float = 0.0) -> dict:
    """Explore ``world_name`` from scratch with ``rule`` for up to ``limit_s`` of sim time (coverage is scored
    there), then up to ``finish_s`` more for a run still going to end by itself and walk home.

    ``save``: an .npz path for the figure (final SLAM map, true trajectory, the world's raster, the goals)."""
    from spider.runtime.vocabulary import Explore
    from spider_eval.harness import NavHarness

    world = world_by_name(world_name)
    name, rule, overrides = rule, *parse_rule(rule)
    h = NavHarness(world, seed=seed, static_map=False, rule=rule, map_period_s=2.0, explorer=overrides)
    h.at(0.5, lambda hh: hh.nav.handle(Explore()))
    t_95 = [None, None]
    last = [0.0]

    def until(hh):
        cov = hh.record.coverage
        if cov and t_95[0] is None and cov[-1][1] >= 0.95:
            t_95[0], t_95[1] = cov[-1][0], hh.walked_m()
        if hh.record.t[-1] - last[0] > 30:
            last[0] = hh.record.t[-1]
            print(f"[explore {rule}] t={hh.record.t[-1]:.0f} s coverage {cov[-1][1] if cov else 0:.3f} {hh.nav.status}", file=sys.stderr)
        return hh.record.t[-1] > 1.0 and not hh.nav.active

    h.run(limit_s, until=until)
    h.fresh_map()
    cov_limit = h.coverage()  # what the map knows at the limit (or when the run ended before it)
    walked_limit = h.walked_m()
    if finish_s > 0 and h.nav.active:
        h.run(finish_s, until=until)
        h.fresh_map()
    m = h.metrics()
    ended = not h.nav.active
    goals = h.nav.goals
    ret = [g for g in goals if g.get("kind") == "return"]
    done_t = next((g["t_start"] for g in ret), None)  # when the explorer said "nothing left": the way home starts
    home = ret[-1] if ret else None
    truth = np.asarray(h.record.truth)
    home_err = float(np.hypot(*(truth[-1, :2] - np.asarray(world.spawn[:2])))) if len(truth) else None
    if save:
        g = world.grid
        np.savez_compressed(save, map=h.map.data, map_res=h.map.resolution, map_origin=np.asarray(h.map.origin)[:2],
                            truth_map=g.data, truth_res=g.resolution, truth_origin=np.asarray(g.origin)[:2],
                            path=truth[::10, :2], goals=np.array([gg["goal"][:2] for gg in goals], dtype=float).reshape(-1, 2),
                            goal_status=np.array([gg["status"] for gg in goals]), rule=rule)
    h.close()
    return {
        "rule": name, "world": world_name, "limit_s": limit_s, "time_to_95_s": t_95[0], "distance_to_95_m": t_95[1],
        "coverage_at_limit": cov_limit, "walked_at_limit_m": walked_limit, "coverage_end": h.coverage(),
        "ended_by_itself": ended and done_t is not None, "exploration_done_s": done_t,
        "returned_home": bool(home is not None and home["status"] == "succeeded"),
        "home_s": None if home is None or home["status"] != "succeeded" else home.get("t_end"), "home_error_m": home_err,
        "sim_s": m["sim_s"], "walked_m": m["walked_m"],
        "collisions": m["collisions"], "explore_goals": m["nav"]["counters"]["explore_goals"],
        "blacklisted": m["nav"]["counters"]["blacklisted"], "wall_s": m["wall_s"],
        "exploration": m["nav"].get("exploration"),
        "goals": [{"kind": gg.get("kind"), "goal": [round(float(v), 2) for v in gg["goal"][:2]], "status": gg["status"],
                   "reason": gg["reason"], "t_start": round(gg["t_start"], 1), "time_s": round(gg.get("time_s") or 0.0, 1),
                   "path_m": round(gg["path_m"], 2)} for gg in goals],
        "coverage_vs_time": m.get("coverage_vs_time", [])[::5],
    }
