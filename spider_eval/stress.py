"""SLAM stress walks through generated buildings (spider_sim.worlds.buildings): ATE and map scores per walk.

Two ways to walk a building's route, both with the sim's lidar (spider_sim.lidar.SweepingLidar:
the same sweeping, noisy, quantised RPLidar casting into the same MuJoCo scene) and the real SLAM
engine (slam.SlamEngine, SlamConfig.for_lidar_360()); SLAM sees scans, odometry and its increment
covariance only, never the truth:

* ``gait_walk``: the real thing, on `spider run`'s own loop. The gait engine walks the MuJoCo
  spider along the route (a harness follower steers it from the true pose, as a person with a
  remote would); the odometry is the gait's own (gait.engine.GaitEngine.odometry, commanded motion after its limits). Slow: the
  physics runs at about 10x real time on a quiet core and the walker makes 0.15 m/s.
* ``kinematic_walk``: the body is moved along the route (turn in place, then straight at
  ``speed``), no physics: the lidar casts from the moving body in the same scene. The odometry is
  the true motion corrupted by a gait-like drift model (``GaitDrift``: per-walk scale and heading
  biases plus random walk), with parameters measured from gait walks (see ``GaitDrift``). Fast
  enough for 50 buildings of 100..300 m of route each.
  It is two steps: ``record_kinematic`` (the sim part: scans, truth, the drift model's random
  draws) and ``replay_kinematic`` (odometry at any drift scale, SLAM, scores), so a record can be
  cached (spider_eval/walk_cache.py) and SLAM re-run alone; the two give the same rows as one walk.

``drift_scale`` k multiplies the odometry's error: in the gait walk, the error of each
inter-scan odometry increment relative to the true increment (its SE(2) log) is multiplied by k
(k = 1 is the gait's own odometry, unchanged); in the kinematic walk, every bias and noise of the
drift model is multiplied by k. The covariance handed to SLAM grows by k^2 in both.

Every walk is checked for feasibility: the true trajectory's clearance from the floor plan's walls
must exceed the spider's footprint radius (its neutral feet, spider.navigation.navigator.footprint_radius_m),
and in the gait walk MuJoCo must report no contact of the robot with a wall. A walk that touched a
wall is ``collided``: it is no test of SLAM and the benchmark counts it apart.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from scipy import ndimage

import se2
from spider.session.metrics import ate_rmse_m, map_scores
from spider_eval.slot import PosesOnly
from spider_sim.worlds.buildings import Building, clip_route
from spider.robot.hal import TICK_S


@dataclass(frozen=True)
class GaitDrift:
    """Odometry error model of the walking gait: per-walk biases (around the measured ones) and white noise.

    Means measured with ``scripts/bench_slam_stress.py --calibrate`` (a real gait walk of the CI
    building, 28.4 m, its odometry increments fitted against the truth; odometry alone 1.08 m ATE):
    the gait over-reports nothing sideways, under-reports forward motion and turns by 3-4 %, and
    its heading drifts by 1 deg per metre walked. Each walk draws its biases as mean x (1 + spread N(0, 1)).
    The white noise is what accumulates: the residual of the odometry over 1 m windows (not per scan: the
    body sways within each gait cycle and the per-scan residual, 0.002 m / sqrt(m) forward, averages out
    over a cycle; modelled per scan it made a random walk ten times the gait's). Measured on a real gait
    walk of a 30 m plain corridor (spider_sim.worlds.buildings.small_corridor): 0.0003 m / sqrt(m) forward and
    sideways, 0.001 rad / sqrt(m) in heading over 1-8 m windows; taken here with a margin.
    """

    scale: float = -0.033  # forward scale error (odometry / truth - 1)
    lateral_per_m: float = 0.0004  # sideways slip per metre forward [m/m]
    turn_scale: float = -0.039  # turn scale error
    yaw_per_m: float = -0.018  # heading bias per metre walked [rad/m]
    spread: float = 0.33  # relative std of the per-walk biases
    noise_xy_per_sqrt_m: float = 0.0005  # white noise on each increment [m / sqrt(m)] (gait: 0.0003 over 1-8 m)
    noise_yaw_per_sqrt_m: float = 0.0015  # [rad / sqrt(m)] (gait: 0.001 over 1-8 m)


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def route_motion(route: np.ndarray, start_yaw: float, speed_mps: float, turn_rate_rps: float,
                 dt_s: float, still_s: float = 0.0) -> np.ndarray:
    """Body poses (T, 3) every dt_s along the route: turn in place to each leg's heading, then walk it.

    still_s: stand at the start this long first (a robot starts from rest: its first scans are not smeared).
    """
    x, y = float(route[0, 0]), float(route[0, 1])
    yaw = float(start_yaw)
    poses = [(x, y, yaw)] * int(round(still_s / dt_s))
    for a, b in zip(route[:-1], route[1:]):
        target = math.atan2(b[1] - a[1], b[0] - a[0])
        turn = se2.wrap(target - yaw)
        n = int(math.ceil(abs(turn) / (turn_rate_rps * dt_s)))
        for i in range(1, n + 1):
            poses.append((x, y, se2.wrap(yaw + turn * i / n)))
        yaw = target
        d = math.hypot(b[0] - a[0], b[1] - a[1])
        n = int(math.ceil(d / (speed_mps * dt_s)))
        for i in range(1, n + 1):
            poses.append((a[0] + (b[0] - a[0]) * i / n, a[1] + (b[1] - a[1]) * i / n, yaw))
        x, y = float(b[0]), float(b[1])
    return np.asarray(poses)


def _world(building: Building):  # noqa: ANN202
    from pathlib import Path

    from spider_sim.worlds.world import World

    return World(name=building.name, yaml_path=Path(f"{building.name}.yaml"), grid=building.grid, spawn=building.spawn)


def _slam_engine(spawn: np.ndarray, config=None):  # noqa: ANN001, ANN202
    from slam import SlamConfig, SlamEngine

    return SlamEngine(config or SlamConfig.for_lidar_360(), initial_pose=spawn)


def clearance_m(building: Building, xy: np.ndarray) -> np.ndarray:
    """Distance [m] from each point (N, 2) to the nearest wall of the floor plan (0 outside the free space)."""
    g = building.grid
    dist = ndimage.distance_transform_edt(g.data == 0) * g.resolution
    rc = np.clip(g.world_to_cell(np.asarray(xy, dtype=float)), 0, np.array(dist.shape) - 1)
    return dist[rc[:, 0], rc[:, 1]]


def _footprint_m() -> float:
    from spider.robot.description import load_description
    from spider.robot.footprint import footprint_radius_m

    return footprint_radius_m(load_description())


def _score(engine, building: Building, truth_stamps, truth_poses, odom_poses, wall_s: float, sim_s: float,
           mode: str, drift_scale: float, wall_contacts: int = 0) -> dict:  # noqa: ANN001
    engine.finish()
    stamps, poses = engine.trajectory()
    slam_map = engine.occupancy_map(0.05)
    scores = map_scores(slam_map, building.grid)
    ts, tp = np.asarray(truth_stamps), np.asarray(truth_poses)
    clear = float(clearance_m(building, tp[:, :2]).min()) if len(tp) else float("nan")
    footprint = _footprint_m()
    return {
        "building": building.name, "kind": building.kind, "seed": building.seed, "mode": mode, "drift_scale": drift_scale,
        "route_m": round(building.route_length_m, 2), "scans": int(len(stamps)),
        "ate_m": ate_rmse_m(stamps, poses, ts, tp),
        "odometry_ate_m": ate_rmse_m(ts, np.asarray(odom_poses), ts, tp),
        "final_error_m": float(np.hypot(*(poses[-1, :2] - tp[-1, :2]))) if len(poses) else float("nan"),
        **scores, "loop_closures": int(engine.loop_closures), "sim_s": round(sim_s, 2), "wall_s": round(wall_s, 2),
        "clearance_m": round(clear, 3), "footprint_m": round(footprint, 3), "wall_contacts": int(wall_contacts),
        "collided": bool(clear < footprint or wall_contacts > 0),
        "degenerate_directions": int(engine.local.degenerate), "odometry_fallbacks": int(engine.local.odometry_fallbacks),
        "odometry_scale": [round(float(v), 4) for v in (engine.local.odometry_scale.factors
                                                        if engine.local.odometry_scale is not None else np.ones(3))],
        "_map": slam_map, "_poses": poses, "_truth": tp, "_odom": np.asarray(odom_poses),
    }


@dataclass
class KinematicRecord:
    """What a kinematic walk's sim part produced: every scan, the truth at its stamp, the drift draws.

    The scans and the truth do not depend on the drift scale, and the drift model's random draws are
    standard normals (``spread_z`` per walk, ``noise_z`` per scan) taken from the same stream as the
    lidar's noise, so ``replay_kinematic`` gives the odometry of any drift scale from one record,
    exactly as the walk would have (spider_eval/walk_cache.py stores records keyed by their inputs).
    """

    stamps: np.ndarray  # (S,) scan stamps [s]
    angles: np.ndarray  # (S, N) [rad]
    ranges: np.ndarray  # (S, N) [m], NaN = no return
    offsets: np.ndarray  # (S, N) [s] since the stamp
    quality: np.ndarray  # (S, N) uint8
    truth: np.ndarray  # (S, 3) body pose at each stamp
    spread_z: np.ndarray  # (4,) standard normals of the per-walk bias spread
    noise_z: np.ndarray  # (S, 3) standard normals of each increment's white noise
    sim_s: float  # time walked [s]
    wall_s: float  # wall time the recording took [s]

    def scans(self):  # noqa: ANN201
        from spider.robot.hal import LidarScan

        for i in range(len(self.stamps)):
            yield LidarScan(stamp=float(self.stamps[i]), angles=self.angles[i], ranges=self.ranges[i],
                            offsets=self.offsets[i], quality=self.quality[i])


def record_kinematic(building: Building, seed: int = 0, speed_mps: float = 0.15, turn_rate_rps: float = 0.5,
                     dt_s: float = TICK_S, max_route_m: float | None = None, still_s: float = 1.0) -> KinematicRecord:
    """The sim part of a kinematic walk: move the body along the route, cast the lidar, draw the drift noise."""
    from spider.robot.description import load_description
    from spider_sim.lidar import SweepingLidar
    from spider_sim.robot import SimRobot

    t_wall = time.perf_counter()
    robot = SimRobot(world=_world(building), seed=seed, lidar=False)
    m, d, ids = robot.model, robot.data, robot.ids
    desc = load_description()
    rng = np.random.default_rng([seed, 7])
    lidar = SweepingLidar(m, d, desc.lidar, ids.lidar_site, rng)
    route = building.route
    if max_route_m is not None:
        route = clip_route(route, max_route_m)
    path = route_motion(route, building.spawn[2], speed_mps, turn_rate_rps, dt_s, still_s)
    spread_z = rng.standard_normal(4)  # same stream position as the walk always drew them
    z = float(desc.stance_body_height_m)
    spawn = np.asarray(building.spawn, dtype=float)
    scans, truth_poses, noise_z = [], [], []
    stamps_all = np.arange(1, len(path) + 1) * dt_s
    for i, pose in enumerate(path):
        t = float(stamps_all[i])
        d.qpos[ids.root_qpos:ids.root_qpos + 3] = (pose[0], pose[1], z)
        d.qpos[ids.root_qpos + 3:ids.root_qpos + 7] = _yaw_quat(pose[2])
        mujoco.mj_kinematics(m, d)
        lidar.cast(t)
        for scan in lidar.pop_scans():
            scans.append(scan)
            truth_poses.append(_pose_at(path, stamps_all, scan.stamp, spawn, dt_s))
            noise_z.append(rng.standard_normal(3))
    robot.close()
    return KinematicRecord(
        stamps=np.array([s.stamp for s in scans], dtype=float), angles=np.array([s.angles for s in scans]),
        ranges=np.array([s.ranges for s in scans]), offsets=np.array([s.offsets for s in scans]),
        quality=np.array([s.quality for s in scans], dtype=np.uint8), truth=np.asarray(truth_poses, dtype=float).reshape(-1, 3),
        spread_z=spread_z, noise_z=np.asarray(noise_z, dtype=float).reshape(-1, 3), sim_s=float(stamps_all[-1]),
        wall_s=time.perf_counter() - t_wall)


def drift_odometry(record: KinematicRecord, spawn: np.ndarray, drift_scale: float = 1.0,
                   drift: GaitDrift | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The drifting odometry (S, 3) at each scan and each increment's covariance (S, 3, 3), for drift x drift_scale.

    GaitDrift's per-walk biases (mean x (1 + spread z)) and white noise (per sqrt(m) walked), all x k.
    """
    drift = drift or GaitDrift()
    k = float(drift_scale)
    spread = 1.0 + drift.spread * record.spread_z
    bias = dict(scale=drift.scale * spread[0] * k, lateral=drift.lateral_per_m * spread[1] * k,
                turn=drift.turn_scale * spread[2] * k, yaw=drift.yaw_per_m * spread[3] * k)
    prev_truth = np.asarray(spawn, dtype=float).copy()
    odom = prev_truth.copy()
    poses, covs = [], []
    for truth, zn in zip(record.truth, record.noise_z):
        inc = se2.relative(prev_truth, truth)
        dist = math.hypot(inc[0], inc[1])
        noisy = np.array([
            inc[0] * (1 + bias["scale"]) + drift.noise_xy_per_sqrt_m * k * math.sqrt(dist) * zn[0],
            inc[1] + bias["lateral"] * abs(inc[0]) + drift.noise_xy_per_sqrt_m * k * math.sqrt(dist) * zn[1],
            inc[2] * (1 + bias["turn"]) + bias["yaw"] * dist + drift.noise_yaw_per_sqrt_m * k * math.sqrt(dist) * zn[2],
        ])
        odom = se2.compose(odom, noisy)
        var_xy = (0.05 * max(k, 1.0)) ** 2 * max(dist, 1e-4)  # the gait odometry's own model, times k^2
        var_yaw = (0.05 * max(k, 1.0)) ** 2 * max(dist, 1e-4) + (0.1 * max(k, 1.0)) ** 2 * abs(inc[2])
        poses.append(odom)
        covs.append(np.diag([var_xy, var_xy, var_yaw]))
        prev_truth = truth
    return np.asarray(poses).reshape(-1, 3), np.asarray(covs).reshape(-1, 3, 3)


def replay_kinematic(building: Building, record: KinematicRecord, drift_scale: float = 1.0,
                     drift: GaitDrift | None = None, config=None) -> dict:  # noqa: ANN001
    """SLAM over a recorded kinematic walk with drift x drift_scale -> scores (config: a SlamConfig, default the spider's)."""
    t_wall = time.perf_counter()
    odom, covs = drift_odometry(record, np.asarray(building.spawn, dtype=float), drift_scale, drift)
    engine = None  # started at the first scan: at the spawn moved by the odometry until then
    for scan, o, c in zip(record.scans(), odom, covs):
        if engine is None:
            engine = _slam_engine(o, config)
        engine.add_scan(scan, odom_pose=o, odom_cov=c)
    row = _score(engine, building, record.stamps, record.truth, odom, time.perf_counter() - t_wall + record.wall_s,
                 record.sim_s, "kinematic", float(drift_scale))
    row["slam_wall_s"] = round(time.perf_counter() - t_wall, 2)
    return row


def kinematic_walk(building: Building, seed: int = 0, drift_scale: float = 1.0, speed_mps: float = 0.15,
                   turn_rate_rps: float = 0.5, drift: GaitDrift | None = None, dt_s: float = TICK_S,
                   max_route_m: float | None = None, still_s: float = 1.0) -> dict:
    """Move the body along the route (no physics), lidar casting in the scene, SLAM on drifting odometry -> scores.

    still_s: the body stands this long at the spawn before it walks (as the gait walk stands up first).
    record_kinematic + replay_kinematic: the same numbers as walking it in one go.
    """
    rec = record_kinematic(building, seed, speed_mps, turn_rate_rps, dt_s, max_route_m, still_s)
    return replay_kinematic(building, rec, drift_scale, drift)


def _pose_at(path: np.ndarray, stamps: np.ndarray, t: float, spawn: np.ndarray, dt_s: float) -> np.ndarray:
    """Body pose at time t on the sampled path (pose i at stamps[i]; the spawn at 0)."""
    i = int(math.floor(t / dt_s)) - 1  # path[i] is at (i + 1) dt
    a = spawn if i < 0 else path[min(i, len(path) - 1)]
    b = path[min(i + 1, len(path) - 1)]
    s = min(max(t / dt_s - (i + 1), 0.0), 1.0)
    return se2.interpolate(np.asarray(a, dtype=float), np.asarray(b, dtype=float), s)


class RouteFollower:
    """Harness steering for the omnidirectional walker: turn towards the next waypoint, walk, correct sideways."""

    def __init__(self, route: np.ndarray, speed_mps: float = 0.15, turn_rate_rps: float = 0.5, reach_m: float = 0.15) -> None:
        self.route, self.speed, self.turn_rate, self.reach = np.asarray(route, dtype=float), speed_mps, turn_rate_rps, reach_m
        self.i = 1
        self.done = False

    def command(self, pose: np.ndarray):  # noqa: ANN201
        from gait.commands import Stop, Walk

        while self.i < len(self.route) and math.hypot(*(self.route[self.i] - pose[:2])) < self.reach:
            self.i += 1
        if self.i >= len(self.route):
            self.done = True
            return Stop()
        a, b = self.route[self.i - 1], self.route[self.i]
        heading = math.atan2(b[1] - a[1], b[0] - a[0])
        err = se2.wrap(heading - pose[2])
        if abs(err) > 0.15:
            return Walk(0.0, 0.0, math.copysign(self.turn_rate, err) if abs(err) > 0.3 else 2.0 * err * self.turn_rate)
        # cross-track error (left of the leg positive) -> sideways correction
        u = (b - a) / max(np.hypot(*(b - a)), 1e-9)
        cross = float(u[0] * (pose[1] - a[1]) - u[1] * (pose[0] - a[0]))
        return Walk(self.speed, float(np.clip(-1.0 * cross, -0.05, 0.05)), float(np.clip(1.5 * err, -0.3, 0.3)))


class RouteFollowerSource:
    """The route follower as a person source of the stack: it steers from the true pose, as a person with a remote would."""

    name = "route-follower"

    def __init__(self, robot: Any, follower: RouteFollower, settle_s: float) -> None:
        self.robot, self.follower, self.settle_s = robot, follower, float(settle_s)

    @property
    def done(self) -> bool:
        return self.follower.done

    def command(self, t: float):  # noqa: ANN201
        return None if t <= self.settle_s else self.follower.command(np.asarray(self.robot.true_pose(), dtype=float))


class DriftedOdometry(PosesOnly):
    """The estimator slot of a stress walk: SLAM on the loop's scan events with their odometry error scaled.

    Each scan's odometry increment since the previous scan is compared with the true increment (the
    event's truth at the same stamps); its error (SE(2) log) is multiplied by ``k`` before the
    engine sees it, and the increment covariance by k^2 (k = 1: the gait's own odometry, unchanged).
    """

    def __init__(self, engine: Any, k: float) -> None:
        self.engine, self.k = engine, float(k)
        self.latest: Any = None
        self.truth_stamps: list[float] = []
        self.truth_poses: list[np.ndarray] = []
        self.odom_poses: list[np.ndarray] = []
        self.walked_m = 0.0
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (odom, truth, injected) at the last scan

    @property
    def loop_closures(self) -> int:
        from spider.estimators.slam_runner import count_loop_closures

        return count_loop_closures(self.engine)

    def submit(self, event: Any) -> None:
        o, tr = np.asarray(event.odom, dtype=float), np.asarray(event.truth, dtype=float)
        if self._prev is None:
            inj = o  # the gait's odometry starts at the spawn (zero motion unless it moved)
            self.latest = self.engine.add_scan(event.scan, odom_pose=inj)
        else:
            o0, tr0, inj0 = self._prev
            inc_odom, inc_true = se2.relative(o0, o), se2.relative(tr0, tr)
            err = se2.log(se2.relative(inc_true, inc_odom))
            inj = se2.compose(inj0, se2.compose(inc_true, se2.exp(self.k * err)))
            self.latest = self.engine.add_scan(event.scan, odom_pose=inj, odom_cov=np.asarray(event.odom_cov) * self.k ** 2)
            self.walked_m += float(np.hypot(*inc_true[:2]))
        self.truth_stamps.append(float(event.scan.stamp))
        self.truth_poses.append(tr)
        self.odom_poses.append(inj)
        self._prev = (o, tr, inj)


class _WallContacts:
    """Observer: control ticks (every 5th) with the robot touching a wall; a progress bar over metres walked."""

    name = "wall-contacts"

    def __init__(self, robot: Any, slot: DriftedOdometry, bar: Any = None) -> None:
        self.robot, self.slot, self.bar = robot, slot, bar
        self.contacts = 0

    def publish(self, snap: Any) -> None:
        if snap.tick % 5 == 0:
            self.contacts += bool(self.robot.collisions())
            if self.bar is not None and snap.tick % 25 == 0:
                self.bar.n = round(self.slot.walked_m, 1)
                self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def gait_walk(building: Building, seed: int = 0, drift_scale: float = 1.0, speed_mps: float = 0.15,
              max_sim_s: float | None = None, progress: bool = False) -> dict:
    """Walk the route with the real gait in MuJoCo on `spider run`'s loop; SLAM on the gait's odometry (error x drift_scale) -> scores.

    The loop (spider/runtime/loop.py) is configured for evaluation: the sim as fast as it can, sim
    truth, the route follower as the person at the stack, ``DriftedOdometry`` in the estimator slot.
    """
    from gait.engine import GaitEngine
    from gait.params import gait_params_from
    from spider.runtime.command_source import CommandStack
    from spider.runtime.loop import ControlLoop, LoopConfig
    from spider.runtime.stream import StateStream
    from spider.runtime.truth import SimTruth
    from spider_sim.robot import SimRobot

    t_wall = time.perf_counter()
    robot = SimRobot(world=_world(building), seed=seed)
    desc = robot.description
    params = gait_params_from(desc.gait_defaults, desc.stance_foot_radius_m, desc.stance_body_height_m, desc.foot_radius_m)
    gait = GaitEngine(desc.geometry(), params)
    spawn = np.asarray(building.spawn, dtype=float)
    slot = DriftedOdometry(_slam_engine(spawn), drift_scale)
    follower = RouteFollower(building.route, speed_mps)
    max_sim_s = max_sim_s or 4.0 * building.route_length_m / speed_mps + 60.0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(building.route_length_m, 1), desc=building.name, unit="m", leave=False)
    stream = StateStream()
    contacts = stream.attach(_WallContacts(robot, slot, bar))
    stack = CommandStack(persons=[RouteFollowerSource(robot, follower, settle_s=3.0)])  # stand up before walking
    loop = ControlLoop(robot, gait, stack, slot, stream, spawn, LoopConfig(duration_s=max_sim_s, pace="sim"),
                       truth=SimTruth(robot))
    loop.run()
    stream.close()
    robot.close()
    row = _score(slot.engine, building, slot.truth_stamps, slot.truth_poses, slot.odom_poses, time.perf_counter() - t_wall,
                 robot.now(), "gait", float(drift_scale), contacts.contacts)
    row["route_done"] = bool(follower.done)
    row["walked_m"] = round(slot.walked_m, 2)
    return row
