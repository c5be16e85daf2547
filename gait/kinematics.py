"""Leg forward kinematics over numpy arrays: the joint convention shared by gait, sim and real.

Convention (one leg, all legs at once with arrays):
    The coxa axis is vertical at the leg's mount point ``mount`` (body frame) and the leg points
    along ``yaw + q_coxa`` (counter-clockwise from body x). In the leg's vertical plane, with r
    outward and z up, the femur axis sits ``coxa`` metres out from the coxa axis; femur and tibia
    are pitch joints whose positive direction lifts the distal end:

        r = coxa + femur * cos(q_femur) + tibia * cos(q_femur + q_tibia)
        z =        femur * sin(q_femur) + tibia * sin(q_femur + q_tibia)
        foot = mount + (r cos(yaw + q_coxa), r sin(yaw + q_coxa), z)

    q = 0 is the leg stretched out horizontally. The standing pose has q_tibia < 0 (knee up,
    the spider's elbow choice). The foot point is the centre of the spherical foot.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class LegGeometry(NamedTuple):
    """Geometry of the eight legs, the kinematic part of the robot description."""

    mount: np.ndarray  # (8, 3) coxa axis positions in the body frame [m]
    yaw: np.ndarray  # (8,) leg direction at q_coxa = 0 [rad]
    coxa: float  # coxa axis -> femur axis [m]
    femur: float  # femur axis -> tibia axis [m]
    tibia: float  # tibia axis -> foot centre [m]
    lower: np.ndarray  # (3,) joint lower limits [rad] (coxa, femur, tibia)
    upper: np.ndarray  # (3,) joint upper limits [rad]


def leg_plane_fk(geom: LegGeometry, q_femur: np.ndarray, q_tibia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Foot (r, z) in the leg plane, relative to the coxa axis at mount height [m]."""
    a = q_femur + q_tibia
    r = geom.coxa + geom.femur * np.cos(q_femur) + geom.tibia * np.cos(a)
    z = geom.femur * np.sin(q_femur) + geom.tibia * np.sin(a)
    return r, z


def foot_positions(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """Foot centres in the body frame for joint angles ``q`` (8, 3) [rad] -> (8, 3) [m]."""
    q = np.asarray(q, dtype=float)
    r, z = leg_plane_fk(geom, q[:, 1], q[:, 2])
    heading = geom.yaw + q[:, 0]
    return geom.mount + np.stack([r * np.cos(heading), r * np.sin(heading), z], axis=-1)
