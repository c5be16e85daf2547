"""The shadow twin's predictor: a second MuJoCo twin, built from the NOMINAL description, without a lidar.

It takes the joint targets the robot was sent through the same servo layer (clamping, 12-bit
quantisation, targets latched on PWM periods) and predicts the body's motion on a flat floor. It
needs body motion only, so it has no lidar and no walls. It steps at the robot twin's 2 ms. At 4 ms
(first chosen: 3.1 % of a core instead of 4.2 % per sim second) the integration error was larger than
the faults it is there to see. The seven-leg gait, with its faster swings, turned 1.3 deg/m more than
the 2 ms robot (-2.0 against -0.69 deg/m, L3 folded, 0.2 m/s, on an open floor; 3 ms: -1.23).
After `--adapt` that showed as 0.021 rad per 5 s window against a 0.025 rad threshold, and alarms
came back. On the eight-leg gaits it was most of the nominal heading residual: a 0.97 % turn scale
error that a turn gain had to cancel.

In the sim the shadow is therefore the robot's own model, and what is left of the residual is the
estimator (SLAM) and the world. A real robot adds its model error (servo backlash, a foot's real
friction). Its thresholds are to be measured on its own nominal walks, the way
scripts/bench_twin.py --series measures the twin's (docs/design.md).
"""

from __future__ import annotations

import numpy as np

from spider.robot.description import RobotDescription, load_description
from spider_sim.robot import SimRobot
from spider_sim.spider_model import TIMESTEP_S

SHADOW_TIMESTEP_S = TIMESTEP_S  # the robot twin's own step (the module docstring says why not coarser)


class ShadowModel:
    """spider.twin.predictor.Predictor over a lidar-less SimRobot on a flat floor."""

    def __init__(self, description: RobotDescription | None = None, timestep_s: float = SHADOW_TIMESTEP_S) -> None:
        desc = description if description is not None else load_description()
        self.description = desc
        self.sim = SimRobot(world=None, lidar=False, description=desc)
        self.sim.model.opt.timestep = float(timestep_s)
        self.sim.dt = float(timestep_s)
        self.sim.latch_steps = max(1, round(0.02 / timestep_s))
        self.sim.reset(0)
        self._t = 0.0

    def step(self, q_targets: np.ndarray, powered: bool, dt: float) -> np.ndarray:
        """The loop's order: targets out, then the power switch, then the physics up to the next tick."""
        sim = self.sim
        sim.command_joints(q_targets)
        if bool(powered) != sim.servo_power:
            sim.set_servo_power(bool(powered))
        self._t += float(dt)
        sim.sleep_until(self._t)
        return self.pose()

    def pose(self) -> np.ndarray:
        return np.array(self.sim.true_pose())

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.sim.data.qpos.copy(), self.sim.data.qvel.copy()

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        import mujoco

        self.sim.data.qpos[:] = qpos
        self.sim.data.qvel[:] = qvel
        mujoco.mj_forward(self.sim.model, self.sim.data)

    def reanchor(self, pose: np.ndarray) -> None:
        x, y, yaw = (float(v) for v in pose)
        self.sim.teleport(x, y, yaw)

    def anchored(self, qpos: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """``qpos`` with the body carried to ``pose`` (3,) [m, m, rad] (height, tilt, joints kept): a window's start state."""
        import mujoco

        out = np.array(qpos, dtype=float)
        adr = self.sim.ids.root_qpos
        w, x, y, z = out[adr + 3:adr + 7]
        yaw0 = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        dyaw = float(pose[2]) - float(yaw0)
        dq = np.array([np.cos(dyaw / 2), 0.0, 0.0, np.sin(dyaw / 2)])
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, dq, out[adr + 3:adr + 7].copy())
        out[adr:adr + 2] = pose[:2]
        out[adr + 3:adr + 7] = quat
        return out
