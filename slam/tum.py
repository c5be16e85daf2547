"""TUM trajectory files (``t x y z qx qy qz qw`` per line), written and read as SE(2) poses.

Writer: z = 0 and the yaw as a quaternion about z (qx = qy = 0, qz = sin(yaw/2), qw = cos(yaw/2)).
Reader: yaw = atan2(2 (qw qz + qx qy), 1 - 2 (qy^2 + qz^2)) (the z-y-x yaw of any 3D rotation);
'#' comments and blank lines are skipped; a malformed line raises TumFormatError naming the line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slam.text_table import read_rows


class TumFormatError(ValueError):
    """A TUM trajectory file is malformed; the message names file and line."""


def write_tum(path: str | Path, stamps: np.ndarray, poses: np.ndarray) -> Path:
    """Write stamps (N,) [s] and SE(2) poses (N, 3) [m, m, rad] as a TUM file."""
    path = Path(path)
    stamps, poses = np.asarray(stamps, dtype=float).reshape(-1), np.asarray(poses, dtype=float).reshape(-1, 3)
    if len(stamps) != len(poses):
        raise ValueError(f"{len(stamps)} stamps but {len(poses)} poses")
    half = poses[:, 2] / 2.0
    zeros = np.zeros(len(poses))
    rows = np.stack([stamps, poses[:, 0], poses[:, 1], zeros, zeros, zeros, np.sin(half), np.cos(half)], axis=1)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as f:
        f.write("# timestamp x y z qx qy qz qw\n")
        for row in rows:
            f.write(f"{row[0]:.6f} {row[1]:.6f} {row[2]:.6f} 0 0 0 {row[6]:.9f} {row[7]:.9f}\n")
    return path


def _check_row(values: list[float]) -> str | None:
    if not np.all(np.isfinite(values)):
        return "non-finite value"
    q = np.array(values[4:])
    if not 0.5 < np.linalg.norm(q) < 1.5:
        return f"quaternion {q} is not unit length"
    return None


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file -> stamps (N,) [s], SE(2) poses (N, 3) [m, m, rad] (yaw from the quaternion)."""
    a = read_rows(path, "t x y z qx qy qz qw", TumFormatError, "TUM trajectory", _check_row)
    if not len(a):
        raise TumFormatError(f"{path}: no poses (empty trajectory)")
    qx, qy, qz, qw = (a[:, k] / np.linalg.norm(a[:, 4:], axis=1) for k in (4, 5, 6, 7))
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy**2 + qz**2))
    return a[:, 0], np.stack([a[:, 1], a[:, 2], yaw], axis=1)
