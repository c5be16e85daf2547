"""The spider's footprint: the circle its standing feet span, from the robot description.

One definition for the costmap's robot radius (spider/navigation), the sim's clearance measures
(spider/observers/nav_evaluation.py) and the stress suites' feasibility check.
"""

from __future__ import annotations

import numpy as np

from spider.robot.description import RobotDescription


def footprint_radius_m(desc: RobotDescription) -> float:
    """Radius [m] of the circle about the body centre that holds every neutral foot (ball included).

    The spider's footprint is its legs' span: each foot stands ``stance_foot_radius_m`` out from its
    coxa mount along the leg's yaw. While walking a foot swings +-max_stride/2 along the direction
    of travel, which is covered by the obstacle stop's margin rather than by the costmap's radius.
    """
    mount = np.asarray(desc.mount_m, dtype=float)[:, :2]
    out = np.stack([np.cos(desc.yaw_rad), np.sin(desc.yaw_rad)], axis=1) * float(desc.stance_foot_radius_m)
    return float(np.max(np.hypot(*(mount + out).T)) + float(desc.foot_radius_m))
