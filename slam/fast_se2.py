"""Scalar SE(2) operations on single (3,) poses for the per-scan hot path.

slam.se2 is vectorised over leading axes; on one pose its numpy overhead (stack, wrap) costs
tens of microseconds a call, which adds up at hundreds of scans per second. Same conventions;
transform_points is slam.se2's (already one vectorised expression).
"""

from __future__ import annotations

import math

import numpy as np

from slam.se2 import transform_points  # noqa: F401  (one numpy expression: as fast on one pose)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a * b for single poses (3,)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], _wrap(a[2] + b[2])])


def inverse(a: np.ndarray) -> np.ndarray:
    """a^-1 for a single pose (3,)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], _wrap(-a[2])])


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 * b for single poses (3,)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, _wrap(b[2] - a[2])])

