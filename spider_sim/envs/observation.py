"""The observation's parts: their names and sizes in order, and selecting a subset of them."""

from __future__ import annotations

import numpy as np

from spider.errors import ConfigError

# What the real robot also knows: its own commands (the DS3218 reports no position, there is no IMU).
ROBOT_KNOWN_PARTS = ("joint_targets", "last_action", "gait_phase", "gait_params", "gait_targets", "gait_stance")

# Base parts in observation order (the task appends "last_action" and its own parts).
BASE_STRUCTURE = {
    "body_height": 1,
    "body_orientation": 4,
    "body_linear_velocity": 3,
    "body_angular_velocity": 3,
    "joint_targets": 24,
    "joint_positions": 24,
    "joint_velocities": 24,
    "foot_contacts": 8,
}


def select_parts(full: dict[str, int], parts: str | tuple[str, ...] | list[str] | None) -> tuple[dict[str, int], np.ndarray | None]:
    """The observation structure restricted to ``parts`` (kept in canonical order) and the indices to take.

    ``parts``: None (everything), "robot" (only what the real robot knows too) or part names.
    """
    if parts is None:
        return dict(full), None
    if isinstance(parts, str):
        if parts != "robot":
            raise ConfigError(f"observation_parts must be None, 'robot' or a list of part names ({', '.join(full)}), got {parts!r}")
        parts = [p for p in full if p in ROBOT_KNOWN_PARTS]
    unknown = [p for p in parts if p not in full]
    if unknown or not parts:
        raise ConfigError(f"unknown observation part(s) {', '.join(unknown) or '(none given)'}; valid: {', '.join(full)}")
    index, start, kept = [], 0, {}
    for name, size in full.items():
        if name in parts:
            index.append(np.arange(start, start + size))
            kept[name] = size
        start += size
    return kept, np.concatenate(index)
