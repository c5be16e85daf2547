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


class ObservationLayout:
    """Where each base part of the full observation comes from: index arrays resolved once, for the
    compiled gather of spider_sim/envs/readout.py (instead of a list of small arrays to concatenate).

    The base parts, in ``BASE_STRUCTURE`` order: the free joint's z and quaternion (qpos), the body's
    linear velocity rotated into the body frame (``xmat.T @ qvel``), its angular velocity (qvel, body
    frame already), the servos' quantised setpoints (ctrl), the hinges' qpos and qvel, the foot
    contacts and the last action; the task's parts follow at ``task`` (None: the task has none).
    """

    def __init__(self, full: dict[str, int], ids) -> None:
        at, start = {}, 0
        for name, size in full.items():
            at[name] = np.arange(start, start + size)
            start += size
        self.size = start
        r, v = ids.root_qpos, ids.root_dof
        self.qpos_dst = np.concatenate([at["body_height"], at["body_orientation"], at["joint_positions"]])
        self.qpos_src = np.concatenate([np.arange(r + 2, r + 7), ids.joint_qpos.ravel()])
        self.qvel_dst = np.concatenate([at["body_angular_velocity"], at["joint_velocities"]])
        self.qvel_src = np.concatenate([np.arange(v + 3, v + 6), ids.joint_dof.ravel()])
        self.ctrl_dst, self.ctrl_src = at["joint_targets"], ids.ctrl.ravel()
        self.linear = slice(int(at["body_linear_velocity"][0]), int(at["body_linear_velocity"][-1]) + 1)
        self.contacts = slice(int(at["foot_contacts"][0]), int(at["foot_contacts"][-1]) + 1)
        last = at["last_action"]
        self.last_action = slice(int(last[0]), int(last[-1]) + 1)
        self.task = slice(self.last_action.stop, start) if start > self.last_action.stop else None
        self.body, self.root_dof = int(ids.body), int(v)
