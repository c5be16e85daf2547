"""Compose the simulated scene: a world (floor + walls, group 0) and the spider at the world's spawn pose.

The spider spec (spider_sim/spider_model.py) is attached under a frame at the spawn pose with the
prefix ``spider/``; ``SceneIds`` hands the backend every index it needs, resolved once, so nothing
looks names up while stepping.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from spider.robot.description import RobotDescription
from spider_sim.spider_model import build_spider_spec, joint_names, yaw_quat

PREFIX = "spider/"
# Midphase (a BVH over a body's geoms) only prunes collision checks. Between the world body (floor
# + walls) and each robot body it costs more than it saves for small worlds: built-in worlds of
# 19-43 world geoms step 1.5-8 us faster without it, a 128-geom clutter world 6.6 us slower.
MIDPHASE_MIN_WORLD_GEOMS = 64


class SceneIds(NamedTuple):
    """Indices into the compiled scene model, arrays indexed [leg, joint] like joint targets."""

    body: int  # body id of spider/body
    root_qpos: int  # qpos address of the freejoint (x y z qw qx qy qz)
    root_dof: int  # dof address of the freejoint (vx vy vz wx wy wz)
    joint_qpos: np.ndarray  # (8, 3) qpos address of each hinge
    joint_dof: np.ndarray  # (8, 3) dof address of each hinge
    ctrl: np.ndarray  # (8, 3) ctrl index of each servo (its position setpoint)
    act: np.ndarray  # (8, 3) act index of each servo (its slew-limited setpoint)
    actuator: np.ndarray  # (8, 3) actuator id of each servo
    foot_site: np.ndarray  # (8,) site ids foot_L1..foot_R4
    foot_geom: np.ndarray  # (8,) geom ids of the foot spheres (-1: a missing leg, built without)
    lidar_site: int  # site id of the lidar's scan origin
    spawn: tuple[float, float, float]  # x [m], y [m], yaw [rad] the body started at


def add_plain_floor(spec: mujoco.MjSpec, half_size_m: float = 20.0) -> None:
    """A flat floor (group 0) and a light: the scene when no world is given."""
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[half_size_m, half_size_m, 0.5], rgba=[0.5, 0.5, 0.48, 1], group=0)
    spec.worldbody.add_light(name="sun", pos=[0, 0, 8.0], dir=[0.0, 0.0, -1.0], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, castshadow=False)


def build_scene_spec(desc: RobotDescription, world=None, wall_height_m: float = 0.5) -> tuple[mujoco.MjSpec, tuple[float, float, float]]:
    """The scene as an MjSpec and the spawn pose; ``world`` is a spider_sim.worlds.world.World or None (flat floor)."""
    spec = mujoco.MjSpec()
    spec.modelname = "spider_scene" if world is None else f"spider_{world.name}"
    spec.compiler.degree = False
    robot = build_spider_spec(desc)
    spec.option.timestep = robot.option.timestep
    spec.option.integrator = robot.option.integrator
    spec.option.solver = robot.option.solver
    spec.option.disableflags = robot.option.disableflags
    if world is None:
        add_plain_floor(spec)
        spawn = (0.0, 0.0, 0.0)
    else:
        from spider_sim.worlds.world import add_world_to_spec

        add_world_to_spec(spec, world, wall_height_m=wall_height_m)
        spawn = tuple(float(v) for v in world.spawn)
    if len(spec.worldbody.geoms) < MIDPHASE_MIN_WORLD_GEOMS:
        spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)
    frame = spec.worldbody.add_frame(pos=[spawn[0], spawn[1], 0.0], quat=yaw_quat(spawn[2]))
    spec.attach(robot, frame=frame, prefix=PREFIX)
    return spec, spawn  # type: ignore[return-value]


def scene_ids(model: mujoco.MjModel, desc: RobotDescription, spawn: tuple[float, float, float]) -> SceneIds:
    """Resolve the names of the attached spider in a compiled scene."""

    def ident(kind: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(model, kind, PREFIX + name)
        if i < 0:
            raise KeyError(f"scene has no {kind.name} named '{PREFIX + name}'")
        return i

    names = joint_names(desc)
    joints = np.array([ident(mujoco.mjtObj.mjOBJ_JOINT, n) for n in names])
    actuators = np.array([ident(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in names])
    root = ident(mujoco.mjtObj.mjOBJ_JOINT, "root")
    return SceneIds(
        body=ident(mujoco.mjtObj.mjOBJ_BODY, "body"),
        root_qpos=int(model.jnt_qposadr[root]),
        root_dof=int(model.jnt_dofadr[root]),
        joint_qpos=model.jnt_qposadr[joints].reshape(8, 3),
        joint_dof=model.jnt_dofadr[joints].reshape(8, 3),
        ctrl=model.actuator_ctrladr[actuators].reshape(8, 3),
        act=model.actuator_actadr[actuators].reshape(8, 3),
        actuator=actuators.reshape(8, 3),
        foot_site=np.array([ident(mujoco.mjtObj.mjOBJ_SITE, f"foot_{leg}") for leg in desc.leg_names]),
        # -1 where a missing leg (a fault of the description) was built without its foot
        foot_geom=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{PREFIX}foot_{leg}") for leg in desc.leg_names]),
        lidar_site=ident(mujoco.mjtObj.mjOBJ_SITE, "lidar"),
        spawn=spawn,
    )


def build_scene(desc: RobotDescription, world=None, wall_height_m: float = 0.5) -> tuple[mujoco.MjModel, SceneIds]:
    """Compile world + spider -> (model, ids). ``world``: a World, or None for a flat floor."""
    spec, spawn = build_scene_spec(desc, world, wall_height_m)
    model = spec.compile()
    return model, scene_ids(model, desc, spawn)
