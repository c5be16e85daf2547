"""Degenerate scan matches: which directions a match pins down, and the odometry where it does not.

Zhang, Kaess and Singh 2016 (On degeneracy of optimization-based state estimation problems): the
eigenvectors of the match's information whose eigenvalues fall below a threshold span the directions
the measurement cannot determine (a featureless corridor's axis); there the solution is remapped to
the prior's (the odometry's) component, in the others the match stands. The information is the sum
of the surface normals n n^T of the matched points (refine.normal_information: Censi 2007's Fisher
information of point-to-line matching, without the noise scale), so its eigenvalue along a direction
counts the points that constrain it.
"""

from __future__ import annotations

import math

import numpy as np


def remap_degenerate(pose: np.ndarray, prior: np.ndarray, information: np.ndarray,
                     min_points: float) -> tuple[np.ndarray, int]:
    """The matched pose (3,) with its position along each degenerate direction taken from the prior (3,).

    information (2, 2): the match's translation information in the frame of the poses. Returns the
    remapped pose and the number of degenerate directions (0, 1 or 2). Heading is left to the match
    (walls give it even in a corridor).
    """
    w, v = np.linalg.eigh(np.asarray(information, dtype=float))
    out = np.asarray(pose, dtype=float).copy()
    n = 0
    for i in range(2):
        if w[i] < min_points:
            d = v[:, i]
            out[:2] += d * float(d @ (np.asarray(prior[:2], dtype=float) - out[:2]))
            n += 1
    return out, n


def axis_information(information: np.ndarray, yaw_rad: float) -> np.ndarray:
    """(2,) information of the match along the body's x and y axes (the body at heading yaw_rad)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    ux, uy = np.array([c, s]), np.array([-s, c])
    info = np.asarray(information, dtype=float)
    return np.array([ux @ info @ ux, uy @ info @ uy])


def constrained_axes(information: np.ndarray, yaw_rad: float, min_points: float) -> np.ndarray:
    """(3,) bool: the match pins down body x, body y, heading.

    Heading counts as pinned when twice min_points lie on lines (two parallel corridor walls give it).
    """
    ax = axis_information(information, yaw_rad) >= min_points
    return np.array([ax[0], ax[1], float(np.trace(information)) >= 2.0 * min_points])


def constraint_information(information: np.ndarray, yaw_rad: float, base: np.ndarray, full_points: float) -> np.ndarray:
    """Information (3, 3) of a node-to-submap constraint: ``base`` with each weak direction scaled down.

    information (2, 2): the match's translation information in the submap frame, the node at heading
    yaw_rad there (the pose graph's translation error is in the node's frame, pose_graph.edge_errors).
    A direction that ``full_points`` or more points constrain keeps the base information; fewer scale
    it by their share (a featureless corridor's axis: about 0), so a match that slid along a corridor
    (a look-alike piece further on) cannot pull the graph along it. ``full_points`` <= 0: base unchanged.
    """
    out = np.asarray(base, dtype=float).copy()
    if full_points <= 0:
        return out
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rot = np.array([[c, -s], [s, c]])
    w, v = np.linalg.eigh(rot.T @ np.asarray(information, dtype=float) @ rot)  # in the node's frame
    root = (v * np.sqrt(np.clip(w / full_points, 1e-6, 1.0))) @ v.T  # scale^(1/2) in the match's eigenbasis
    out[:2, :2] = root @ out[:2, :2] @ root
    out[:2, 2] = root @ out[:2, 2]
    out[2, :2] = out[:2, 2]
    return out
