"""Faults (spider/robot/faults.py) in the MuJoCo twin: built into the MjSpec, or switched on in a compiled model.

Each kind acts on the servo's ``pid`` actuator (spider_sim/spider_model.py) or the leg's tibia:

    limp      kp = kv = 0 (biasprm): no holding torque; the joint keeps its damping, armature, frictionloss
    stuck     ctrlrange = at +- 1e-6 rad: MuJoCo clamps every setpoint to the angle, so the servo holds it
              with its full torque whatever it is told (``servo_targets`` still shows what it was told)
    weak      forcerange x torque_fraction (the position gain stays: it saturates sooner)
    slow      slewmax (dynprm[1]) x speed_fraction: the setpoint moves that much slower
    offset    biasprm[0] = kp * offset: force = kp (setpoint + offset - q) - kv qdot, so the joint
              (``joint_positions``, the limb's true angle) settles offset from its setpoint
    missing   built: no tibia capsule, no foot geom, the tibia body is the tibia servo's horn
              (HORN_MASS_KG). Switched on: the tibia's and foot's geoms stop colliding and turn
              invisible, the tibia body's mass and inertia become the horn's (``mj_setConst``
              refreshes the derived masses); the geoms stay in the model, inert
    friction  the foot geom's sliding coefficient (the foot has contact priority over the floor)

Both paths give the same physics except ``missing``, whose switched-on leg keeps its (inert) geoms:
a model's geom count cannot change without recompiling, and the backend's arrays point into it.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from spider.robot.description import RobotDescription
from spider.robot.faults import Fault

# A stuck servo's ctrlrange: MuJoCo's compiler refuses an empty range; 1e-6 rad is far below a PWM tick.
STUCK_HALF_RANGE_RAD = 1e-6
HORN_MASS_KG = 0.003  # the tibia servo's horn, left on the femur when the tibia snaps
HORN_INERTIA_KG_M2 = (2e-7, 2e-7, 2e-7)
# Model fields a switched-on fault writes; SimRobot.reset puts them back from a snapshot.
MUTABLE_FIELDS = ("actuator_biasprm", "actuator_ctrlrange", "actuator_forcerange", "actuator_dynprm", "geom_contype",
                  "geom_conaffinity", "geom_rgba", "geom_friction", "body_mass", "body_inertia", "body_ipos")


def fault_at(desc: RobotDescription, leg: int, joint: int | None) -> Fault | None:
    """The description's fault on servo (leg, joint), or on the leg itself when ``joint`` is None."""
    for f in desc.faults:
        if f.leg_index == leg and f.joint_index == joint:
            return f
    return None


# -- built into the spec ------------------------------------------------------------------------
def servo_fault_spec(servo: mujoco.MjsActuator, fault: Fault | None, desc: RobotDescription) -> None:
    """Apply a servo fault to a ``pid`` actuator spec already set up with the nominal servo."""
    if fault is None:
        return
    kp = desc.servo.position_gain_nm_per_rad
    if fault.kind == "limp":
        servo.biasprm = [0.0] * len(servo.biasprm)
    elif fault.kind == "stuck":
        at = float(np.deg2rad(fault.value))
        servo.inheritrange = 0.0
        servo.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        servo.ctrlrange = [at - STUCK_HALF_RANGE_RAD, at + STUCK_HALF_RANGE_RAD]
    elif fault.kind == "weak":
        servo.forcerange = [-desc.servo.stall_torque_nm * fault.value, desc.servo.stall_torque_nm * fault.value]
    elif fault.kind == "slow":
        servo.dynprm[1] = desc.servo.no_load_speed_rad_s * fault.value
    elif fault.kind == "offset":
        servo.biasprm[0] = kp * float(np.deg2rad(fault.value))


def horn_only(tibia: mujoco.MjsBody) -> None:
    """A missing leg's tibia body: the tibia servo's horn, no geoms (set explicitly: nothing to infer it from)."""
    tibia.explicitinertial = True
    tibia.mass = HORN_MASS_KG
    tibia.inertia = list(HORN_INERTIA_KG_M2)
    tibia.ipos = [0.0, 0.0, 0.0]


# -- switched on in a compiled model ------------------------------------------------------------
class FaultSites(NamedTuple):
    """Where the faults act in a compiled model."""

    actuator: np.ndarray  # (8, 3) actuator ids
    tibia_body: np.ndarray  # (8,) body ids of the tibias
    foot_geom: np.ndarray  # (8,) foot geom ids (-1: built without, a missing leg)


def _set_const(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """``mj_setConst`` without losing the run: it recomputes the derived masses at qpos0 and leaves
    ``data`` there, so the state is kept around it (a leg lost mid-walk must not teleport the body)."""
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    mujoco.mj_setConst(model, data)
    mujoco.mj_setState(model, data, state, spec)
    mujoco.mj_forward(model, data)


def snapshot(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Copies of the fields faults write (the model as built)."""
    return {name: getattr(model, name).copy() for name in MUTABLE_FIELDS}


def restore(model: mujoco.MjModel, data: mujoco.MjData, snap: dict[str, np.ndarray]) -> None:
    """Undo every switched-on fault: the model as it was built."""
    masses_changed = not np.array_equal(model.body_mass, snap["body_mass"])
    for name, value in snap.items():
        getattr(model, name)[:] = value
    if masses_changed:
        _set_const(model, data)


def switch_on(model: mujoco.MjModel, data: mujoco.MjData, sites: FaultSites, fault: Fault) -> None:
    """Make ``fault`` act from the next step on (the mid-run form of ``servo_fault_spec``/``horn_only``)."""
    leg = fault.leg_index
    if fault.joint is not None:
        a = int(sites.actuator[leg, fault.joint_index])
        if fault.kind == "limp":
            model.actuator_biasprm[a, :] = 0.0
        elif fault.kind == "stuck":
            at = float(np.deg2rad(fault.value))
            model.actuator_ctrlrange[a] = (at - STUCK_HALF_RANGE_RAD, at + STUCK_HALF_RANGE_RAD)
        elif fault.kind == "weak":
            model.actuator_forcerange[a] *= fault.value
        elif fault.kind == "slow":
            model.actuator_dynprm[a, 1] *= fault.value
        elif fault.kind == "offset":
            model.actuator_biasprm[a, 0] = -model.actuator_biasprm[a, 1] * np.deg2rad(fault.value)  # biasprm[1] = -kp
        return
    if fault.kind == "friction":
        if sites.foot_geom[leg] >= 0:
            model.geom_friction[sites.foot_geom[leg], 0] = fault.value
        return
    if fault.kind == "missing":
        body = int(sites.tibia_body[leg])
        geoms = np.flatnonzero(model.geom_bodyid == body)
        model.geom_contype[geoms] = 0
        model.geom_conaffinity[geoms] = 0
        model.geom_rgba[geoms, 3] = 0.0
        model.body_mass[body] = HORN_MASS_KG
        model.body_inertia[body] = HORN_INERTIA_KG_M2
        model.body_ipos[body] = 0.0
        _set_const(model, data)
