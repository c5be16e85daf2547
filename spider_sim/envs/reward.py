"""Reward terms and the health check of the spider envs, as plain functions (they add up to the reward).

    reward_forward = w_forward * v_heading              v_heading = (dxy / dt) . (cos h, sin h)  [m/s]
    reward_ctrl    = -w_ctrl * sum_i (a_i - a_prev_i)^2 (action rate: jerk on the servos)
    reward_energy  = -w_energy * P_mech                 P_mech = sum_j |tau_j * qdot_j|, step mean [W]
    reward_survive = w_survive if healthy else 0
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numba
import numpy as np


class RewardWeights(NamedTuple):
    """Weights of the four reward terms."""

    forward: float  # per m/s along the target heading
    ctrl: float  # per unit squared action change
    energy: float  # per W of mechanical servo power
    survive: float  # per healthy step


def heading_velocity(velocity_xy, heading_rad: float) -> float:
    """Body velocity (vx, vy) [m/s] projected on the target heading (world frame) [m/s]."""
    return float(velocity_xy[0]) * math.cos(heading_rad) + float(velocity_xy[1]) * math.sin(heading_rad)


def _squared_norm(v: np.ndarray) -> float:
    return float(v.dot(v))


def reward_terms(
    w: RewardWeights, v_heading: float, action: np.ndarray, last_action: np.ndarray, power_w: float, is_healthy: bool
) -> dict[str, float]:
    """The named reward terms of one step; the reward is their sum."""
    return {
        "reward_forward": w.forward * v_heading,
        "reward_ctrl": -w.ctrl * _squared_norm(action - last_action),
        "reward_energy": -w.energy * float(power_w),
        "reward_survive": w.survive if is_healthy else 0.0,
    }


_DIVERGED = np.array([mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC,
                      mujoco.mjtWarning.mjWARN_BADCTRL], dtype=int)


def diverged(data: mujoco.MjData) -> bool:
    """True once MuJoCo met a NaN/inf/huge state since the last mj_resetData (it then resets the data itself)."""
    return bool(data.warning.number[_DIVERGED].any())


@numba.njit(cache=True)
def healthy_kernel(qpos: np.ndarray, qvel: np.ndarray, warnings: np.ndarray, z: float, up_z: float, z_lo: float, z_hi: float,
             cos_tilt: float) -> bool:
    for w in _DIVERGED:
        if warnings[w] > 0:
            return False
    for v in qpos:
        if not math.isfinite(v):
            return False
    for v in qvel:
        if not math.isfinite(v):
            return False
    return z_lo <= z <= z_hi and up_z >= cos_tilt


def healthy(data: mujoco.MjData, body: int, root_qpos: int, z_range: tuple[float, float], max_tilt_rad: float) -> bool:
    """True while the state is finite (and MuJoCo flagged no divergence), the body height is in ``z_range`` [m]
    and its tilt <= ``max_tilt_rad`` (up_z, the world z component of the body's z axis, is cos(tilt))."""
    return bool(healthy_kernel(data.qpos, data.qvel, data.warning.number, float(data.qpos[root_qpos + 2]), float(data.xmat[body, 8]),
                         z_range[0], z_range[1], math.cos(max_tilt_rad)))
