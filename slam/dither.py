"""Grid dithering: quasi-random turns and sub-cell shifts of the grids a scan is binned into.

A lattice aligned with a straight wall puts the whole wall at the same phase to its cells, and
what binning does there (a voxel mean split across a cell boundary, hits and grazing misses sharing
a cell row) is then the same along the wall and from one scan or submap to the next: it stops
being noise and becomes a bias. Along a plain corridor, axis-aligned submaps and body-frame voxels
turned the heading by ~0.2 deg per 60 m, always the same way for a given offset of the walls to the
cells (the opposite way for the mirror image; near zero with both grids turned). Turned by a
different angle per scan / per submap, the wall crosses every phase and the bias averages out.
The angles and offsets come from Roberts' R2 low-discrepancy sequence (evenly spread for any run
length, deterministic: a run replays bit for bit).
"""

from __future__ import annotations

import math

import numpy as np

import se2
from slam.preprocess import voxel_filter

_PLASTIC = 1.324717957244746  # x^3 = x + 1: R2's generator (Roberts 2018)
_A1, _A2 = 1.0 / _PLASTIC, 1.0 / _PLASTIC**2


def r2(index: int) -> tuple[float, float]:
    """The index-th point of the R2 sequence in [0, 1)^2."""
    return (0.5 + _A1 * index) % 1.0, (0.5 + _A2 * index) % 1.0


def submap_frame(pose: np.ndarray, index: int, span_rad: float, resolution_m: float) -> np.ndarray:
    """Frame (3,) of submap ``index`` started at ``pose``: turned by a quasi-random angle in
    [-span/2, span/2) and shifted by a quasi-random fraction of a cell; the pose's (x, y, 0) when span is 0."""
    out = np.array([pose[0], pose[1], 0.0])
    if span_rad <= 0:
        return out
    u, v = r2(index)
    out[2] = (u - 0.5) * span_rad
    out[:2] += resolution_m * np.array([v, (u + v) % 1.0])
    return out


def turned_voxel_filter(points: np.ndarray, voxel_m: float, index: int, span_rad: float) -> np.ndarray:
    """voxel_filter of ``points`` (K, 2) in voxels turned by the index-th angle in [0, span) (0: as voxel_filter)."""
    if span_rad <= 0 or len(points) == 0:
        return voxel_filter(points, voxel_m)
    turn = np.array([0.0, 0.0, r2(index)[0] * span_rad])
    return se2.transform_points(se2.inverse(turn), voxel_filter(se2.transform_points(turn, points), voxel_m))


def rotate_information(information: np.ndarray, angle_rad: float) -> np.ndarray:
    """A (2, 2) information matrix given in a frame turned by angle_rad, expressed in the outer frame."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    rot = np.array([[c, -s], [s, c]])
    return rot @ np.asarray(information, dtype=float) @ rot.T
