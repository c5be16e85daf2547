"""Kinematics and gait generation: plain numpy, no MuJoCo, no hardware (DESIGN.md layers)."""

from gait.commands import GaitCommand, LegFoot, LegJoints, LegLost, LegRestored, Posture, ServoPower, SetPattern, Stop, Walk
from gait.engine import GaitEngine
from gait.kinematics import LegGeometry, foot_positions, leg_ik, leg_plane_fk, neutral_feet
from gait.params import GaitParams, gait_params_from
from gait.phase import PATTERNS
from gait.stability import stability_margin

__all__ = [
    "GaitCommand", "GaitEngine", "GaitParams", "LegFoot", "LegGeometry", "LegJoints", "LegLost", "LegRestored", "PATTERNS", "Posture",
    "ServoPower", "SetPattern", "Stop", "Walk", "foot_positions", "gait_params_from", "leg_ik",
    "leg_plane_fk", "neutral_feet", "stability_margin",
]
