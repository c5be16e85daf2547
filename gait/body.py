"""Body pose over the planted feet: where the feet are in the body frame when the body shifts and leans.

The walking frame is the nominal body frame: level, at the nominal body height, origin at the body
centre. The body pose (x, y, z, roll, pitch, yaw) is the body frame relative to the walking frame
(z: height above nominal; roll, pitch, yaw as ZYX intrinsic, R = Rz(yaw) Ry(pitch) Rx(roll)).
Feet fixed in the walking frame are seen in the body frame at R^T (p - t).
"""

from __future__ import annotations

import math

import numpy as np


def rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix (3, 3) R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def feet_in_body(feet_walk: np.ndarray, body_pose: np.ndarray) -> np.ndarray:
    """Feet (N, 3) [m] given in the walking frame, seen from a body at pose (x, y, z, roll, pitch, yaw) -> (N, 3)."""
    x, y, z, roll, pitch, yaw = np.asarray(body_pose, dtype=float).tolist()
    rel = np.asarray(feet_walk, dtype=float) - np.array([x, y, z])
    if roll == pitch == yaw == 0.0:
        return rel  # level body: R = I exactly, the product would only cost time
    return rel @ rotation_rpy(roll, pitch, yaw)  # rows: R^T (p - t)


def feet_in_walk(feet_body: np.ndarray, body_pose: np.ndarray) -> np.ndarray:
    """Inverse of ``feet_in_body``: feet (N, 3) in the body frame -> walking frame."""
    pose = np.asarray(body_pose, dtype=float)
    rot = rotation_rpy(pose[3], pose[4], pose[5])
    return np.asarray(feet_body, dtype=float) @ rot.T + pose[:3]


def posture_pose(height_m: float, nominal_height_m: float, roll: float, pitch: float) -> np.ndarray:
    """Body pose (6,) for a posture: coxa axes ``height_m`` above ground, lean roll and pitch [rad]."""
    return np.array([0.0, 0.0, height_m - nominal_height_m, roll, pitch, 0.0])
