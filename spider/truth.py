"""Sim ground truth for the loop's snapshots, read off the sim backend in one explicit place.

The session builds a ``SimTruth`` when the backend is the sim and hands it to the control loop
(``truth=``); the loop never looks for sim-only methods on the robot. Ground truth is for
evaluation and display only: nothing in the stack steers by it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from spider.fall import fallen
from spider.stream import Truth


class SimTruth:
    """Ground truth of a ``spider_sim.SimRobot``: pose, 3-D body pose, fallen (spider/fall.py)."""

    def __init__(self, robot: Any) -> None:
        self.robot = robot

    def sample(self) -> Truth:
        r = self.robot
        position, quat = r.true_pose_3d()
        rpy = r.body_rpy()
        return Truth(pose=np.asarray(r.true_pose(), dtype=float), position=position, quat_wxyz=quat,
                     fallen=fallen(float(position[2]), float(rpy[0]), float(rpy[1])))
