"""Kinematics and gait generation: plain numpy, no MuJoCo, no hardware (DESIGN.md layers)."""

from gait.kinematics import LegGeometry, foot_positions, leg_plane_fk

__all__ = ["LegGeometry", "foot_positions", "leg_plane_fk"]
