"""Angle wrapping for the gait layer, one arithmetic for floats and arrays (gait may not import slam).

Wrapped to [-pi, pi): ``(a + pi) mod 2 pi - pi``. slam.se2.wrap_angle wraps to (-pi, pi] instead;
the two differ only at exactly +-pi.
"""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(a: float) -> float:
    """One angle wrapped to [-pi, pi) [rad], in plain floats (the per-leg, per-tick path)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def wrap_angles(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi) [rad], the same arithmetic as ``wrap_angle`` -> array of a's shape."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
