"""Kinematics and gait generation: plain numpy, no MuJoCo, no hardware (DESIGN.md layers)."""

from gait.kinematics import LegGeometry, foot_positions, leg_ik, leg_plane_fk, neutral_feet

__all__ = ["LegGeometry", "foot_positions", "leg_ik", "leg_plane_fk", "neutral_feet"]
