"""Synthetic CARMEN logs of buildings SLAM has never seen: the CARMEN preset's stress test (plain numpy + numba).

A differential-drive robot (0.3-1 m/s) follows a plan's route (spider_sim/worlds/carmen_plans.py) by pure
pursuit; a 180 deg laser (181 or 361 beams, 80 m maximum, about 1 cm range noise, a few dropouts; beyond
80 m: the no-return value) is ray cast on the plan's raster at 5 Hz; wheel odometry integrates the true
wheel travel with per-log errors (a distance scale error of 1-5 %, a turn scale error, a heading bias
per metre from unequal wheels, random walk noise), so a loop comes back metres off, as the CARMEN robots'
did. The log is real CARMEN text (``FLASER``, or ``ROBOTLASER1`` with the laser 0.2 m ahead of the robot,
and ``ODOM`` at 20 Hz) that slam/carmen.py reads, with ground truth relations in the Freiburg format
(``t1 t2 x y z roll pitch yaw``): local ones (each scan to the one ~2 m of travel on) and revisits
(scans within 1.5 m of each other, more than 20 m of travel apart: a corridor drawn twice fails them).
Everything is a pure function of the seed.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

import se2
from spider_sim.worlds.buildings import Building

NO_RETURN = 81.91  # written for beams beyond the maximum range (MIT's value)
MAX_RANGE_M = 80.0
SCAN_HZ = 5.0
ODOM_HZ = 20.0
SIM_HZ = 100.0
WHEEL_BASE_M = 0.5
LASER_OFFSET = np.array([0.2, 0.0, 0.0])  # ROBOTLASER1 logs: the laser ahead of the robot centre (the hospital: 0.22 m)


@dataclass(frozen=True)
class OdometryError:
    """Per-log wheel odometry errors: what the robot's encoders get wrong."""

    distance_scale: float = 1.0  # reported / true distance (1 +- 0.01..0.05)
    turn_scale: float = 1.0  # reported / true turn
    heading_bias_rad_per_m: float = 0.0  # unequal wheel diameters: heading creeps on straight runs
    noise_m_per_sqrt_m: float = 0.005
    noise_rad_per_sqrt_m: float = np.deg2rad(0.1)
    noise_rad_per_sqrt_rad: float = 0.01

    @classmethod
    def draw(cls, rng: np.random.Generator, drift: float = 1.0) -> "OdometryError":
        """Errors of a CARMEN-era robot (Pioneer-like); ``drift`` scales every systematic one."""
        sign = rng.choice([-1.0, 1.0], 2)
        return cls(distance_scale=1.0 + drift * sign[0] * rng.uniform(0.01, 0.05),
                   turn_scale=1.0 + drift * sign[1] * rng.uniform(0.005, 0.02),
                   heading_bias_rad_per_m=drift * np.deg2rad(rng.uniform(-0.1, 0.1)))


@dataclass
class LogSpec:
    """What one synthetic log is made of (drawn from the seed by ``spec``)."""

    seed: int
    speed_mps: float
    beams: int  # 181 or 361 over 180 deg
    robotlaser: bool  # ROBOTLASER1 with LASER_OFFSET, else FLASER (laser at the robot centre)
    odometry: OdometryError
    range_noise_m: float = 0.01
    dropout: float = 0.01  # share of beams with no return
    max_route_m: float | None = None
    extra: dict = field(default_factory=dict)


def spec(seed: int, drift: float = 1.0) -> LogSpec:
    """The log parameters of ``seed``: speed, laser, message type, odometry errors."""
    rng = np.random.default_rng([seed, 11])
    return LogSpec(seed=seed, speed_mps=float(rng.uniform(0.3, 1.0)), beams=int(rng.choice([181, 361])),
                   robotlaser=bool(rng.integers(2)), odometry=OdometryError.draw(rng, drift))


def drive(route: np.ndarray, start_yaw: float, speed_mps: float, dt_s: float = 1.0 / SIM_HZ,
          lookahead_m: float = 1.0, max_turn_rps: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    """Pure pursuit along the route's polyline -> true poses (T, 3) and body twists (T, 2) [m/s, rad/s].

    Slows down for sharp turns (turn in place when the goal is behind), accelerates at 0.5 m/s^2.
    """
    seg = np.diff(route, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    total = float(cum[-1])
    step_m = 0.05
    s_dense = np.linspace(0.0, total, max(int(total / step_m), 1) + 1)
    k = np.clip(np.searchsorted(cum, s_dense, side="right") - 1, 0, len(lengths) - 1)
    dense = route[k] + seg[k] * ((s_dense - cum[k]) / np.maximum(lengths[k], 1e-12))[:, None]
    ahead = int(round(lookahead_m / step_m))
    pose = np.array([route[0, 0], route[0, 1], start_yaw], dtype=float)
    poses, twists = [pose.copy()], [np.zeros(2)]
    i, v = 0, 0.0
    for _ in range(int(20 * total / max(speed_mps, 0.1) / dt_s) + 1000):
        # progress: the nearest dense route point on the next 2 m
        win = dense[i:i + 41]
        i += int(np.argmin((win[:, 0] - pose[0]) ** 2 + (win[:, 1] - pose[1]) ** 2))
        left = total - s_dense[i]
        if left < 0.05 and math.hypot(route[-1, 0] - pose[0], route[-1, 1] - pose[1]) < 0.1:
            break
        goal = dense[min(i + ahead, len(dense) - 1)]
        c, sn = math.cos(pose[2]), math.sin(pose[2])
        gx, gy = goal[0] - pose[0], goal[1] - pose[1]
        dx, dy = c * gx + sn * gy, -sn * gx + c * gy
        alpha = math.atan2(dy, dx)
        dist = math.hypot(dx, dy)
        target_v = speed_mps * max(0.0, math.cos(alpha)) ** 2 * min(1.0, left + 0.2)
        v = min(target_v, v + 0.5 * dt_s) if target_v > v else max(target_v, v - 1.0 * dt_s)
        w = 2.0 * max(v, 0.15) * math.sin(alpha) / max(dist, 0.3)
        w = max(-max_turn_rps, min(max_turn_rps, w))
        # exact constant-twist step
        th = pose[2]
        if abs(w) > 1e-9:
            r = v / w
            pose = np.array([pose[0] + r * (math.sin(th + w * dt_s) - math.sin(th)),
                             pose[1] - r * (math.cos(th + w * dt_s) - math.cos(th)), th + w * dt_s])
        else:
            pose = np.array([pose[0] + v * dt_s * math.cos(th), pose[1] + v * dt_s * math.sin(th), th])
        poses.append(pose)
        twists.append(np.array([v, w]))
    return np.asarray(poses), np.asarray(twists)


def odometry(poses: np.ndarray, err: OdometryError, rng: np.random.Generator) -> np.ndarray:
    """Wheel odometry (T, 3) from true poses (T, 3): per-step true increments with the errors, integrated."""
    inc = se2.relative(poses[:-1], poses[1:])
    ds = np.hypot(inc[:, 0], inc[:, 1]) * np.sign(inc[:, 0] + 1e-15)
    dth = inc[:, 2]
    a = np.abs(ds)
    ds_m = ds * err.distance_scale + rng.standard_normal(len(ds)) * err.noise_m_per_sqrt_m * np.sqrt(a)
    dth_m = (dth * err.turn_scale + a * err.heading_bias_rad_per_m
             + rng.standard_normal(len(ds)) * (err.noise_rad_per_sqrt_m * np.sqrt(a) + err.noise_rad_per_sqrt_rad * np.sqrt(np.abs(dth))))
    out = np.empty_like(poses)
    out[0] = np.zeros(3)  # the odometry frame starts at its own origin, as a robot's does
    x = y = th = 0.0
    for k in range(len(ds_m)):  # midpoint integration (differential drive)
        mid = th + 0.5 * dth_m[k]
        x += ds_m[k] * math.cos(mid)
        y += ds_m[k] * math.sin(mid)
        th += dth_m[k]
        out[k + 1] = (x, y, th)
    return out


@numba.njit(cache=True, nogil=True)
def _cast(wall: np.ndarray, ox: float, oy: float, res: float, x: float, y: float, angles: np.ndarray,
          max_range: float) -> np.ndarray:  # pragma: no cover - compiled
    """Amanatides-Woo grid traversal: exact distance to the first wall cell's face (axis-aligned walls)."""
    h, w = wall.shape
    out = np.full(len(angles), np.inf)
    gx, gy = (x - ox) / res, (y - oy) / res
    for i in range(len(angles)):
        dx, dy = math.cos(angles[i]), math.sin(angles[i])
        cx, cy = int(math.floor(gx)), int(math.floor(gy))
        step_x = 1 if dx > 0 else -1
        step_y = 1 if dy > 0 else -1
        t_dx = abs(1.0 / dx) if dx != 0 else 1e30
        t_dy = abs(1.0 / dy) if dy != 0 else 1e30
        t_x = ((cx + 1 - gx) if dx > 0 else (gx - cx)) * t_dx
        t_y = ((cy + 1 - gy) if dy > 0 else (gy - cy)) * t_dy
        limit = max_range / res
        t = 0.0
        while t <= limit:
            if t_x < t_y:
                t, cx, t_x = t_x, cx + step_x, t_x + t_dx
            else:
                t, cy, t_y = t_y, cy + step_y, t_y + t_dy
            if cx < 0 or cy < 0 or cx >= w or cy >= h:
                break
            if wall[cy, cx]:
                out[i] = t * res
                break
    return out


def cast_scan(building: Building, laser_pose: np.ndarray, angles: np.ndarray, max_range_m: float = MAX_RANGE_M,
              wall: np.ndarray | None = None) -> np.ndarray:
    """True ranges (N,) [m] from laser_pose (3,) in the plan frame; inf where nothing is within max_range_m.

    wall: the plan's wall mask (grid.data == 100), passed in when casting many scans.
    """
    g = building.grid
    wall = np.ascontiguousarray(g.data == 100) if wall is None else wall
    return _cast(wall, float(g.origin[0]), float(g.origin[1]), float(g.resolution), float(laser_pose[0]),
                 float(laser_pose[1]), np.asarray(angles, dtype=float) + float(laser_pose[2]), float(max_range_m))


@dataclass
class SyntheticLog:
    """A generated log in memory: what was written and the truth behind it."""

    building: Building
    spec: LogSpec
    stamps: np.ndarray  # (S,) scan stamps [s]
    truth: np.ndarray  # (S, 3) true robot poses at the scans (plan frame)
    odom: np.ndarray  # (S, 3) odometry at the scans (odometry frame: starts at 0)
    ranges: np.ndarray  # (S, N) written ranges [m] (NO_RETURN for none)
    angles: np.ndarray  # (N,) [rad]
    odom_stamps: np.ndarray  # (O,) ODOM message stamps
    odom_poses: np.ndarray  # (O, 3)
    route_m: float

    @property
    def start(self) -> np.ndarray:
        return self.truth[0]


def generate(building: Building, log_spec: LogSpec, t0_s: float = 1000.0) -> SyntheticLog:
    """Drive the building's route, cast the laser, integrate the odometry: a SyntheticLog (deterministic)."""
    rng = np.random.default_rng([log_spec.seed, 12])
    route = building.route
    if log_spec.max_route_m is not None:
        from spider_sim.worlds.buildings import clip_route

        route = clip_route(route, log_spec.max_route_m)
    poses, _twists = drive(route, building.spawn[2], log_spec.speed_mps)
    odom = odometry(poses, log_spec.odometry, rng)
    t = t0_s + np.arange(len(poses)) / SIM_HZ
    scan_idx = np.arange(0, len(poses), int(round(SIM_HZ / SCAN_HZ)))
    odom_idx = np.arange(0, len(poses), int(round(SIM_HZ / ODOM_HZ)))
    angles = np.linspace(-np.pi / 2, np.pi / 2, log_spec.beams)
    offset = LASER_OFFSET if log_spec.robotlaser else np.zeros(3)
    ranges = np.empty((len(scan_idx), log_spec.beams))
    wall = np.ascontiguousarray(building.grid.data == 100)
    for row, k in enumerate(scan_idx):
        r = cast_scan(building, se2.compose(poses[k], offset), angles, wall=wall)
        r = r + rng.standard_normal(len(r)) * log_spec.range_noise_m
        r[rng.random(len(r)) < log_spec.dropout] = np.inf
        ranges[row] = np.where(np.isfinite(r) & (r < MAX_RANGE_M), np.round(r, 3), NO_RETURN)
    seg = np.diff(poses[:, :2], axis=0)
    return SyntheticLog(building=building, spec=log_spec, stamps=t[scan_idx], truth=poses[scan_idx], odom=odom[scan_idx],
                        ranges=ranges, angles=angles, odom_stamps=t[odom_idx], odom_poses=odom[odom_idx],
                        route_m=float(np.hypot(seg[:, 0], seg[:, 1]).sum()))


def _fmt(values: np.ndarray, digits: int) -> str:
    return " ".join(f"{v:.{digits}f}" for v in values)


def write_log(log: SyntheticLog, path: str | Path) -> Path:
    """CARMEN text: ODOM lines at 20 Hz and FLASER / ROBOTLASER1 lines in stamp order (slam/carmen.py reads it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    s = log.spec
    lines = [f"# synthetic CARMEN log: {log.building.name}, spider_eval.carmen_stress seed {s.seed}",
             f"# speed {s.speed_mps:.3f} m/s, {s.beams} beams / 180 deg, {'ROBOTLASER1' if s.robotlaser else 'FLASER'},"
             f" odometry distance x{s.odometry.distance_scale:.4f}, turn x{s.odometry.turn_scale:.4f},"
             f" heading bias {np.rad2deg(s.odometry.heading_bias_rad_per_m):.4f} deg/m"]
    events: list[tuple[float, int, str]] = []
    prev = np.vstack([log.odom_poses[:1], log.odom_poses[:-1]])
    dt = 1.0 / ODOM_HZ
    for t, p, q in zip(log.odom_stamps, log.odom_poses, prev):
        d = se2.relative(q, p)
        events.append((t, 0, f"ODOM {_fmt(p, 6)} {d[0] / dt:.4f} {d[2] / dt:.4f} 0.0000 {t:.6f} synth {t:.6f}"))
    res = float(log.angles[1] - log.angles[0])
    for t, p, r in zip(log.stamps, log.odom, log.ranges):
        if s.robotlaser:
            laser = se2.compose(p, LASER_OFFSET)
            events.append((t, 1, f"ROBOTLASER1 0 {-np.pi / 2:.10f} {np.pi:.10f} {res:.12f} {MAX_RANGE_M:.2f} 0.01 0 {len(r)} "
                                 f"{_fmt(r, 3)} 0 {_fmt(laser, 6)} {_fmt(p, 6)} 0.0 0.0 0.55 0.375 1000000.0 {t:.6f} synth {t:.6f}"))
        else:
            events.append((t, 1, f"FLASER {len(r)} {_fmt(r, 3)} {_fmt(p, 6)} {_fmt(p, 6)} {t:.6f} synth {t:.6f}"))
    events.sort(key=lambda e: (e[0], e[1]))
    path.write_text("\n".join(lines + [e[2] for e in events]) + "\n")
    return path


def relation_pairs(log: SyntheticLog, local_m: float = 2.0, every: int = 5, revisit_m: float = 1.5,
                   revisit_travel_m: float = 20.0, max_revisits: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """Scan index pairs: local (every ``every``-th scan to the one ``local_m`` of travel on) and revisits."""
    xy = log.truth[:, :2]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    local_i = np.arange(0, len(xy), every)
    local_j = np.searchsorted(s, s[local_i] + local_m)
    ok = local_j < len(xy)
    local = np.stack([local_i[ok], local_j[ok]], axis=1)
    from scipy.spatial import cKDTree

    sub = np.arange(0, len(xy), 2)
    pairs = np.array(sorted(cKDTree(xy[sub]).query_pairs(revisit_m)), dtype=int).reshape(-1, 2)
    pairs = sub[pairs]
    pairs = pairs[np.abs(s[pairs[:, 1]] - s[pairs[:, 0]]) > revisit_travel_m]
    if len(pairs) > max_revisits:
        pairs = pairs[np.random.default_rng([log.spec.seed, 13]).choice(len(pairs), max_revisits, replace=False)]
    revisit = pairs[np.argsort(pairs[:, 0], kind="stable")] if len(pairs) else pairs
    return local, revisit


def write_relations(log: SyntheticLog, path: str | Path, pairs: np.ndarray) -> Path:
    """``t1 t2 x y z roll pitch yaw`` per pair: the true pose at t2 in the frame of the true pose at t1."""
    path = Path(path)
    rel = se2.relative(log.truth[pairs[:, 0]], log.truth[pairs[:, 1]])
    rows = [f"{log.stamps[i]:.6f} {log.stamps[j]:.6f} {r[0]:.6f} {r[1]:.6f} 0.000000 0.000000 0.000000 {r[2]:.6f}"
            for (i, j), r in zip(pairs, rel)]
    path.write_text("\n".join(rows) + "\n")
    return path


def make_log(seed: int, folder: str | Path, drift: float = 1.0, kind: str | None = None,
             building: Building | None = None, log_spec: LogSpec | None = None) -> dict:
    """Generate and write seed's log: NAME.log, NAME.relations (local + revisits), NAME.revisits -> paths and the log."""
    from spider_sim.worlds.carmen_plans import plan

    b = building or plan(seed, kind)
    log = generate(b, log_spec or spec(seed, drift))
    folder = Path(folder)
    name = f"{b.name}-x{drift:g}"
    local, revisit = relation_pairs(log)
    both = np.concatenate([local, revisit]) if len(revisit) else local
    return {"name": name, "log": write_log(log, folder / f"{name}.log"), "relations": write_relations(log, folder / f"{name}.relations", both),
            "revisits": write_relations(log, folder / f"{name}.revisits", revisit) if len(revisit) else None,
            "synthetic": log}


def map_scores_in_plan(slam_map, building: Building, start: np.ndarray, ghost_m: float = 0.3) -> dict:  # noqa: ANN001
    """The SLAM map (its frame: the first robot pose) against the plan: precision, recall, ghost walls.

    map_precision / map_recall as spider.session.metrics.map_scores (within one cell's diagonal); ghost_wall_share:
    occupied map cells farther than ``ghost_m`` from every true wall (a corridor drawn twice, a smeared
    wall); ghost_wall_m2 their area.
    """
    from scipy.spatial import cKDTree

    from spider.session.metrics import wall_surface

    truth = building.grid
    est = se2.transform_points(np.asarray(start, dtype=float), slam_map.cell_centers(slam_map.occupied()))
    walls = truth.cell_centers(truth.occupied())
    surface = truth.cell_centers(wall_surface(truth))
    if not len(est):
        return {"map_precision": 0.0, "map_recall": 0.0, "ghost_wall_share": 1.0, "ghost_wall_m2": 0.0}
    tol = math.sqrt(2.0) * max(slam_map.resolution, truth.resolution) + 1e-9
    d_est = cKDTree(walls).query(est)[0]
    d_true = cKDTree(est).query(surface)[0]
    return {"map_precision": float(np.mean(d_est <= tol)), "map_recall": float(np.mean(d_true <= tol)),
            "ghost_wall_share": float(np.mean(d_est > ghost_m)),
            "ghost_wall_m2": float(np.sum(d_est > ghost_m) * slam_map.resolution ** 2)}


def run_slam(made: dict, progress: bool = False, config=None) -> dict:  # noqa: ANN001
    """Run the CARMEN preset on a written log the way ``spider slam LOG`` does, score it -> one row.

    made: make_log's result. Relations (all, local, revisits), ATE without alignment (the SLAM frame is
    the first pose, placed at the true start), the odometry's own errors, the map against the plan.
    config: a SlamConfig instead of for_carmen() (to measure a variant); the scans are fed the same way.
    """
    import time

    from slam.evaluation import evaluate_relations_file
    from slam.logs import load_scans, replay

    log: SyntheticLog = made["synthetic"]
    kind, scans, start = load_scans(Path(made["log"]))
    cpu0 = time.process_time()
    if config is None:
        bar = None
        if progress:
            from tqdm import tqdm

            bar = lambda it: tqdm(it, desc="slam", unit="scan", file=sys.stderr, mininterval=0.5)  # noqa: E731
        engine, metrics = replay(kind, scans, start, use_odometry=True, progress=bar)
    else:
        from slam import SlamEngine

        engine = SlamEngine(config, initial_pose=start)
        for scan in scans:
            engine.add_scan(scan, odom_pose=scan.odom_pose)
        engine.finish()
        metrics = {"data_s": float(scans[-1].stamp - scans[0].stamp)}
    cpu_s = time.process_time() - cpu0
    stamps, poses = engine.trajectory()
    odom_stamps = np.array([s.stamp for s in scans])
    odom_poses = np.array([s.odom_pose for s in scans])
    row = {"name": made["name"], "kind": log.building.kind, "seed": log.spec.seed, "route_m": round(log.route_m, 1),
           "scans": len(scans), "speed_mps": round(log.spec.speed_mps, 3), "beams": log.spec.beams,
           "message": "ROBOTLASER1" if log.spec.robotlaser else "FLASER",
           "odometry_distance_scale": round(log.spec.odometry.distance_scale, 4),
           "odometry_turn_scale": round(log.spec.odometry.turn_scale, 4),
           "odometry_heading_bias_deg_per_m": round(float(np.rad2deg(log.spec.odometry.heading_bias_rad_per_m)), 4)}
    r = evaluate_relations_file(stamps, poses, made["relations"])
    ro = evaluate_relations_file(odom_stamps, odom_poses, made["relations"])
    row.update({"trans_mean": r["trans_mean"], "rot_mean_deg": r["rot_mean_deg"], "relations": r["count"],
                "odometry_trans_mean": ro["trans_mean"]})
    if made.get("revisits"):
        rv = evaluate_relations_file(stamps, poses, made["revisits"])
        row.update({"revisit_trans_mean": rv["trans_mean"], "revisit_trans_max": _max_rel(stamps, poses, made["revisits"]),
                    "revisits": rv["count"],
                    "odometry_revisit_trans_mean": evaluate_relations_file(odom_stamps, odom_poses, made["revisits"])["trans_mean"]})
    est = se2.compose(log.start, poses)
    odo = se2.compose(log.start, odom_poses)
    row["ate_m"] = float(np.sqrt(np.mean(np.sum((est[:, :2] - log.truth[:, :2]) ** 2, axis=1))))
    row["odometry_ate_m"] = float(np.sqrt(np.mean(np.sum((odo[:, :2] - log.truth[:, :2]) ** 2, axis=1))))
    row["odometry_end_error_m"] = float(np.hypot(*(odo[-1, :2] - log.truth[-1, :2])))
    slam_map = engine.occupancy_map(0.05)
    row.update(map_scores_in_plan(slam_map, log.building, log.start))
    # the same after the rigid motion that best puts the trajectory on the truth: a map that is only turned
    # a little as a whole (its first pose moved in the optimisation) scores here; a map drawn twice does not
    from slam.evaluation import align_se2

    fit = align_se2(est[:, :2], log.truth[:, :2])
    aligned = map_scores_in_plan(slam_map, log.building, se2.compose(fit, log.start))
    row.update({"map_precision_aligned": aligned["map_precision"], "ghost_wall_share_aligned": aligned["ghost_wall_share"],
                "ate_aligned_m": float(np.sqrt(np.mean(np.sum((se2.transform_points(fit, est[:, :2]) - log.truth[:, :2]) ** 2, axis=1))))})
    row.update({"loop_closures": int(engine.loop_closures), "rejected_closures": int(engine.glob.rejected_closures),
                "degenerate_directions": int(engine.local.degenerate), "odometry_fallbacks": int(engine.local.odometry_fallbacks),
                "cpu_s": round(cpu_s, 1), "cpu_realtime_factor": round(metrics["data_s"] / max(cpu_s, 1e-9), 1)})
    row["_poses"], row["_engine"] = est, engine
    return row


def _max_rel(stamps: np.ndarray, poses: np.ndarray, path: Path) -> float:
    """The largest translational relations error [m] (a single doubled stretch shows here first)."""
    from slam.evaluation import poses_at, read_relations

    t1, t2, rel = read_relations(path)
    p1, ok1, _ = poses_at(stamps, poses, t1)
    p2, ok2, _ = poses_at(stamps, poses, t2)
    ok = ok1 & ok2
    err = se2.relative(rel[ok], se2.relative(p1[ok], p2[ok]))
    return float(np.hypot(err[:, 0], err[:, 1]).max()) if ok.any() else float("nan")
