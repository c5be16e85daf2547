"""A diagnosis window walked in the twin: the fault switched on mid-walk, the window recorded from there.

The tests and scripts/bench_diagnosis.py build their windows here. The twin walks nominally for
``lead_s`` (standing up, reaching a steady gait), then the fault is switched on (``inject_fault``)
and the next ``window_s`` are the window: the joint targets the gait sent, the servo power, the
TRUE body poses plus estimator noise as ``est_poses``. The start state is the twin's own at the
window start: the fault has not acted yet, so it is the state a nominal twin run in parallel on
the same targets would have (the physics is deterministic), which is what the shadow twin holds.

Estimator noise: white Gaussian, EST_NOISE_M per axis and EST_NOISE_RAD in heading per tick (a
scan-matching SLAM's jitter on a good map: a few mm, a fraction of a degree).

An obstacle is a movable box (spider_sim/worlds/world.py's MovableBox) put down ``ahead_m`` in
front of the body (or left, right, behind) at the window start: not in the map, the robot walks
into it. The floor is open (spider_sim's open_floor: no walls), so nothing else is touched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from gait.commands import ServoPower, Walk
from gait.engine import GaitEngine
from spider.robot.description import RobotDescription
from spider.robot.faults import Fault
from spider.robot.hal import TICK_S

EST_NOISE_M = 0.003  # estimator jitter per axis [m]
EST_NOISE_RAD = math.radians(0.3)  # estimator heading jitter [rad]
SLIPPERY_SLIDING = 0.25  # a slippery floor's sliding friction under every foot (the hypotheses use 0.2)
BOX_GAP_M = 0.10  # the obstacle box's near face, this far beyond the body's reach at the window start


@dataclass(frozen=True)
class WalkedWindow:
    """The window's fields (``TwinWindow(**fields)``), what was true, and the twin's exact start activation."""

    fields: dict[str, Any]
    truth: str  # the label the diagnosis should give: "L3.femur limp", "obstacle front", "nominal", ...
    true_poses: np.ndarray  # (T, 3)
    start_act: np.ndarray  # the servo setpoints (activations) at the window start, which the window does not carry
    wall_ticks: int  # ticks of the window with the robot touching a wall of the world (0: the floor plan stayed clear)


def walk_window(description: RobotDescription, truth: str = "nominal", command: Walk = Walk(vx=0.1), lead_s: float = 3.0,
                window_s: float = 5.0, seed: int = 0, est_noise: tuple[float, float] = (EST_NOISE_M, EST_NOISE_RAD),
                power_off: tuple[float, float] | None = None, lidar: bool = True) -> WalkedWindow:
    """Walk the nominal ``description`` with ``command``, switch on ``truth`` at ``lead_s``, record ``window_s``.

    ``truth``: "nominal", "L3.femur limp", "L3.tibia stuck" (at its angle then), "L3 missing",
    "all feet slip" / "left feet slip" / "right feet slip", "obstacle front" (left, right, back).
    ``power_off``: (from, to) [s] into the window the servos are off (limp; the gait keeps commanding).
    ``lidar``: the twin's lidar sweeps (the physics is the same either way) and the window carries the
    scans of its span and the floor's map (without the box: it is not in the map), as the shadow's does.
    """
    from spider_sim.robot import SimRobot

    robot = SimRobot(world=open_floor(float(np.random.default_rng(seed).uniform(-math.pi, math.pi))), seed=seed,
                     description=description, lidar=lidar)
    gait = GaitEngine(description.geometry(), description.gait_params())
    robot.command_joints(gait.step(ServoPower(True), TICK_S))
    robot.set_servo_power(True)
    ticks = int(round(lead_s / TICK_S))
    for k in range(ticks):
        robot.command_joints(gait.step(command if k == 0 else None, TICK_S))
        robot.sleep_until((k + 1) * TICK_S)
    t0 = robot.now()
    qpos, qvel = robot.data.qpos.copy(), robot.data.qvel.copy()
    act = robot.data.act.copy()
    _switch_on(robot, description, truth)
    n = int(round(window_s / TICK_S))
    t, q, poses, powered = np.empty(n), np.empty((n, 8, 3)), np.empty((n, 3)), np.ones(n, dtype=bool)
    walls = 0
    robot.scans()  # the lead's scans are not the window's
    scans: list[tuple[float, Any]] = []
    for k in range(n):
        t[k] = robot.now()
        poses[k] = robot.true_pose()
        if power_off is not None:
            powered[k] = not power_off[0] - 1e-9 <= t[k] - t0 < power_off[1] - 1e-9
            robot.set_servo_power(bool(powered[k]))
        q[k] = gait.step(None, TICK_S)
        robot.command_joints(q[k])
        robot.sleep_until(t0 + (k + 1) * TICK_S)
        walls += any(w.startswith("wall_") for _, w in robot.collisions())
        scans += [(float(scan.stamp), scan) for scan in robot.scans()]
    rng = np.random.default_rng(seed)
    est = poses + rng.normal(size=poses.shape) * (est_noise[0], est_noise[0], est_noise[1])
    fields = dict(t=t, q_targets=q, powered=powered, start_qpos=qpos, start_qvel=qvel, est_poses=est, scans=tuple(scans),
                  grid=robot.world.grid if lidar else None)
    return WalkedWindow(fields, truth, poses, act, walls)


def open_floor(spawn_yaw: float = 0.0) -> Any:
    """A 20 m x 20 m floor without walls, spawn at the centre facing ``spawn_yaw`` [rad], one movable box (hidden)."""
    from slam.map_io import GridMap
    from spider_sim.worlds.world import MovableBox, World

    grid = GridMap(np.zeros((400, 400), dtype=np.int8), 0.05, (-10.0, -10.0, 0.0))
    return World("open_floor", Path("open_floor.yaml"), grid, (0.0, 0.0, spawn_yaw), movable=(MovableBox(0.2, 0.4, 0.4),))


def _switch_on(robot: Any, description: RobotDescription, truth: str) -> None:
    if truth == "nominal":
        return
    what, _, kind = truth.rpartition(" ")
    if what == "obstacle":
        from spider_sim.diagnosis import SIDE_DIRECTIONS, body_reach

        side = kind
        x, y, yaw = robot.true_pose()
        heading = yaw + SIDE_DIRECTIONS[side]
        half = robot.world.movable[0]
        depth = half.half_x_m  # the box faces the robot with its x side
        d = body_reach(robot.model, robot.data, robot.ids, heading) + BOX_GAP_M + depth
        robot.place_box(0, x + d * math.cos(heading), y + d * math.sin(heading), heading)
        return
    if kind == "slip" and what.endswith("feet"):
        prefix = {"all feet": "", "left feet": "L", "right feet": "R"}[what]
        for leg in description.leg_names:
            if leg.startswith(prefix):
                robot.inject_fault({"leg": leg, "kind": "friction", "sliding": SLIPPERY_SLIDING})
        return
    if kind == "missing":
        # switch_on's mj_setConst puts data.qpos back to the model's qpos0 (it computes the constants there):
        # keep the walking robot where it is
        qpos = robot.data.qpos.copy()
        robot.inject_fault({"leg": what, "kind": "missing"})
        robot.data.qpos[:] = qpos
        mujoco.mj_kinematics(robot.model, robot.data)
        return
    if kind == "limp":
        robot.inject_fault({"servo": what, "kind": "limp"})
        return
    if kind == "stuck":
        leg, _, joint = what.partition(".")
        fault = Fault("stuck", leg, joint)
        i, k = fault.leg_index, fault.joint_index
        q = np.clip(robot.joint_positions()[i, k], description.joint_lower_rad[i, k], description.joint_upper_rad[i, k])
        at = float(np.rad2deg(q))
        robot.inject_fault({"servo": what, "kind": "stuck", "at_deg": at})
        return
    raise ValueError(f"walk_window: unknown truth '{truth}'")
