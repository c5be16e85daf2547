"""The MuJoCo spider built from the robot description (MjSpec), so the MJCF cannot drift from it.

Tree (names prefix-free; the scene attaches with prefix "spider/"):
    body (freejoint "root", box + 8 hip servos, site "imu")
      lidar (fixed, cylinder; site "lidar" at description.lidar.mount_m)
      {leg}_coxa  at the mount, yawed by the leg's yaw; hinge "{leg}_coxa" about +z
        {leg}_femur  coxa_m out;  hinge "{leg}_femur" about -y (positive lifts the distal end)
          {leg}_tibia  femur_m out; hinge "{leg}_tibia" about -y; sphere foot + site "foot_{leg}"
This is exactly gait/kinematics.py's convention: in the leg frame x points outward and z up, and a
rotation about -y by +q turns x towards +z.

Servos: one `pid` actuator per joint (MuJoCo >= 3.12) with kp from the description, kv from
``dampratio``, ``slewmax`` = no-load speed (the setpoint, an activation, moves at most that fast)
and ``forcerange`` = +-stall torque. Joint damping, armature and frictionloss model the gearbox.
The description's faults change these per servo or leg (spider_sim/faults.py): a missing leg is
built without its tibia capsule and foot geom (its tibia body is the horn, its foot site stays).

Collisions: only the feet, the body box and the lidar housing collide, and only with the world
(robot geoms contype 2 / conaffinity 1, world geoms contype 1 / conaffinity 1). Every robot geom is
in geom group 1 (world geoms stay in group 0: the lidar casts only against group 0).

Integrator: implicitfast. The servo's velocity gain and the joint damping are stiff at a 2 ms step;
implicitfast integrates them implicitly (stable where Euler would need a smaller step) and, unlike
``implicit``, skips the Coriolis derivatives, so it costs about as much as Euler. RK4 costs 4x.
"""

from __future__ import annotations

import mujoco
import numpy as np

from spider.robot.description import JOINT_NAMES, RobotDescription
from spider_sim.faults import fault_at, horn_only, servo_fault_spec

TIMESTEP_S = 0.002
# Constraint solver: CG. It solves the same convex problem as Newton (converging in one warm-started
# iteration while standing) without Newton's Hessian factorisation: a standing step costs 43 us
# instead of 51 us here. PGS costs 63 us.
SOLVER = mujoco.mjtSolver.mjSOL_CG
# Constraint islands off: the spider is one island, so splitting the problem into islands only
# adds bookkeeping (the same solution; 44 -> 40 us per standing step here).
DISABLE_FLAGS = int(mujoco.mjtDisableBit.mjDSBL_ISLAND)
ROBOT_GEOM_GROUP = 1
ACTUATOR_GROUP = 0  # toggled as a whole by SimRobot.set_servo_power (opt.disableactuator)
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1  # collides with the world (contype 1), never with itself
HIP_SERVO_SIZE_M = (0.020, 0.010, 0.020)  # DS3218 half sizes, 40 x 20 x 40 mm
SEGMENT_RADIUS_M = {"coxa": 0.014, "femur": 0.011, "tibia": 0.007}
POSITION_INPUT = int(mujoco.mjtCtrlInput.mjINPUT_POS)  # one ctrl per servo: the position setpoint
# Foot contacts use sliding friction only (condim 3). The description's torsional and rolling
# coefficients are stored on the foot geom but act only with condim 4 / 6, which cost +10% / +23%
# per step here for a negligible effect on a point-contact rubber ball.
FOOT_CONDIM = 3
PITCH_AXIS = (0.0, -1.0, 0.0)  # femur/tibia: positive angle lifts the distal end
COLORS = {"body": (0.25, 0.27, 0.3, 1), "leg": (0.85, 0.55, 0.15, 1), "foot": (0.1, 0.1, 0.1, 1), "lidar": (0.1, 0.2, 0.6, 1)}


def yaw_quat(yaw_rad: float) -> list[float]:
    """Quaternion (w, x, y, z) of a rotation about +z."""
    return [float(np.cos(yaw_rad / 2)), 0.0, 0.0, float(np.sin(yaw_rad / 2))]


def _robot_geom(body: mujoco.MjsBody, name: str, kind: mujoco.mjtGeom, size, mass: float, rgba, collide: bool, **kw) -> mujoco.MjsGeom:
    geom = body.add_geom(name=name, type=kind, size=list(size) + [0.0] * (3 - len(size)), mass=float(mass), rgba=list(rgba), **kw)
    geom.group = ROBOT_GEOM_GROUP
    geom.contype, geom.conaffinity = (ROBOT_CONTYPE, ROBOT_CONAFFINITY) if collide else (0, 0)
    return geom


def _add_leg(spec: mujoco.MjSpec, parent: mujoco.MjsBody, desc: RobotDescription, i: int) -> None:
    leg = desc.leg_names[i]
    lengths = {"coxa": desc.coxa_m, "femur": desc.femur_m, "tibia": desc.tibia_m}
    masses = {"coxa": desc.coxa_mass_kg, "femur": desc.femur_mass_kg, "tibia": desc.tibia_mass_kg}
    pos, quat = list(desc.mount_m[i]), yaw_quat(desc.yaw_rad[i])
    leg_fault = fault_at(desc, i, None)
    missing = leg_fault is not None and leg_fault.kind == "missing"
    body = parent
    for k, joint in enumerate(JOINT_NAMES):
        name = f"{leg}_{joint}"
        body = body.add_body(name=name, pos=pos, quat=quat)
        hinge = body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1] if joint == "coxa" else list(PITCH_AXIS))
        hinge.range = [float(desc.joint_lower_rad[i, k]), float(desc.joint_upper_rad[i, k])]
        hinge.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        hinge.damping = [desc.joint_damping, 0.0, 0.0]  # MuJoCo 4: linear term first, then polynomial terms
        hinge.armature, hinge.frictionloss = desc.joint_armature, desc.joint_frictionloss
        length = lengths[joint]
        if joint == "tibia" and missing:
            horn_only(body)
        else:
            _robot_geom(body, name, mujoco.mjtGeom.mjGEOM_CAPSULE, [SEGMENT_RADIUS_M[joint]], masses[joint], COLORS["leg"], False, fromto=[0, 0, 0, length, 0, 0])
        servo = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        servo.set_to_pid(kp=desc.servo.position_gain_nm_per_rad, dampratio=desc.servo.dampratio, slewmax=desc.servo.no_load_speed_rad_s, inheritrange=1.0, ctrlspec=POSITION_INPUT)
        servo.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        servo.forcerange = [-desc.servo.stall_torque_nm, desc.servo.stall_torque_nm]
        servo.group = ACTUATOR_GROUP
        servo_fault_spec(servo, fault_at(desc, i, k), desc)
        pos, quat = [length, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    # The foot: a massless rubber ball (its mass is in tibia_mass_kg) centred at the tibia's end.
    # A missing leg has none; its foot site stays, a marker of where the foot would be.
    if not missing:
        foot = _robot_geom(body, f"foot_{leg}", mujoco.mjtGeom.mjGEOM_SPHERE, [desc.foot_radius_m], 0.0, COLORS["foot"], True, pos=[desc.tibia_m, 0, 0])
        foot.friction, foot.condim = list(desc.foot_friction), FOOT_CONDIM
        if leg_fault is not None and leg_fault.kind == "friction":
            foot.friction[0] = leg_fault.value
        foot.priority = 1  # the foot's friction wins over the floor's in a contact
    body.add_site(name=f"foot_{leg}", pos=[desc.tibia_m, 0, 0], size=[0.004, 0, 0])


def build_spider_spec(desc: RobotDescription) -> mujoco.MjSpec:
    """The spider as a standalone MjSpec (robot only: no floor), physics options set."""
    spec = mujoco.MjSpec()
    spec.modelname = desc.name
    spec.compiler.degree = False
    spec.option.timestep = TIMESTEP_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.solver = SOLVER
    spec.option.disableflags = DISABLE_FLAGS
    body = spec.worldbody.add_body(name="body", pos=[0, 0, desc.stance_body_height_m - float(desc.mount_m[:, 2].mean())])
    body.add_freejoint(name="root")
    _robot_geom(body, "body", mujoco.mjtGeom.mjGEOM_BOX, desc.body_size_m / 2, desc.body_mass_kg, COLORS["body"], True)
    for i, leg in enumerate(desc.leg_names):  # the coxa servos sit in the body at the coxa axes
        _robot_geom(body, f"{leg}_hip_servo", mujoco.mjtGeom.mjGEOM_BOX, HIP_SERVO_SIZE_M, desc.hip_servo_mass_kg, COLORS["body"], False, pos=list(desc.mount_m[i]))
    body.add_site(name="imu", size=[0.005, 0, 0])
    # The lidar: housing from the body's top up to just above the scan plane; site at the scan origin.
    lid = desc.lidar
    top, head = desc.body_size_m[2] / 2, float(lid.mount_m[2]) + 0.010
    lidar = body.add_body(name="lidar", pos=list(lid.mount_m))
    centre_z = (top + head) / 2 - float(lid.mount_m[2])
    _robot_geom(lidar, "lidar", mujoco.mjtGeom.mjGEOM_CYLINDER, [0.035, (head - top) / 2], lid.mass_kg, COLORS["lidar"], True, pos=[0, 0, centre_z])
    lidar.add_site(name="lidar", size=[0.005, 0, 0])
    for i in range(len(desc.leg_names)):
        _add_leg(spec, body, desc, i)
    return spec


def joint_names(desc: RobotDescription) -> list[str]:
    """Joint (and actuator) names in (8, 3) row-major order: L1_coxa, L1_femur, ..., R4_tibia."""
    return [f"{leg}_{joint}" for leg in desc.leg_names for joint in JOINT_NAMES]
