"""Sim ground truth for the loop's snapshots, read off the sim backend in one explicit place.

The session builds a ``SimTruth`` when the backend is the sim and hands it to the control loop
(``truth=``) and to the sim-only observers (spider/observers/nav_evaluation.py); outside
spider_sim and spider_eval this is the one place that calls the sim's truth methods. Ground truth
is for evaluation and display only: nothing in the stack steers by it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from spider.robot.fall import fallen
from spider.runtime.stream import Truth


class SimTruth:
    """Ground truth of a ``spider_sim.SimRobot``: pose, 3-D body pose, fallen (spider/robot/fall.py)."""

    def __init__(self, robot: Any) -> None:
        self.robot = robot

    def sample(self) -> Truth:
        """Every tick: one read of the body's position and quaternion (SimRobot.true_pose_3d), the rest from them."""
        position, quat = self.robot.true_pose_3d()
        w, x, y, z = (float(v) for v in quat)
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))  # as SimRobot.body_rpy (ZYX Euler)
        pitch = math.asin(min(max(2 * (w * y - z * x), -1.0), 1.0))
        pose = np.array(self.robot.true_pose(), dtype=float)  # the SE(2) pose exactly as the sim defines it
        return Truth(pose=pose, position=position, quat_wxyz=quat, fallen=fallen(float(position[2]), roll, pitch))

    def contact_pairs(self) -> set[tuple[str, str]]:
        """(robot geom, world geom) names of the robot's contacts with walls and boxes now."""
        return set(self.robot.collisions())

    def feet_xy(self) -> np.ndarray:
        """(8, 2) foot positions [m], world frame."""
        return np.asarray(self.robot.foot_sites(), dtype=float)[:, :2]
