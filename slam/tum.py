"""TUM trajectory files (``t x y z qx qy qz qw`` per line), written and read as SE(2) poses.

Writer: z = 0 and the yaw as a quaternion about z (qx = qy = 0, qz = sin(yaw/2), qw = cos(yaw/2)).
Reader: yaw = atan2(2 (qw qz + qx qy), 1 - 2 (qy^2 + qz^2)) (the z-y-x yaw of any 3D rotation);
'#' comments and blank lines are skipped; a malformed line raises TumFormatError naming the line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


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


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file -> stamps (N,) [s], SE(2) poses (N, 3) [m, m, rad] (yaw from the quaternion)."""
    path = Path(path)
    if not path.is_file():
        raise TumFormatError(f"TUM trajectory not found: {path}")
    rows = []
    with open(path) as f:
        for number, line in enumerate(f, start=1):
            tokens = line.split()
            if not tokens or tokens[0].startswith("#"):
                continue
            if len(tokens) != 8:
                raise TumFormatError(f"{path}:{number}: expected 8 fields 't x y z qx qy qz qw', got {len(tokens)}")
            try:
                values = [float(t) for t in tokens]
            except ValueError:
                raise TumFormatError(f"{path}:{number}: non-numeric field in '{line.strip()}'") from None
            if not np.all(np.isfinite(values)):
                raise TumFormatError(f"{path}:{number}: non-finite value")
            q = np.array(values[4:])
            if not 0.5 < np.linalg.norm(q) < 1.5:
                raise TumFormatError(f"{path}:{number}: quaternion {q} is not unit length")
            rows.append(values)
    if not rows:
        raise TumFormatError(f"{path}: no poses (empty trajectory)")
    a = np.array(rows)
    qx, qy, qz, qw = (a[:, k] / np.linalg.norm(a[:, 4:], axis=1) for k in (4, 5, 6, 7))
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy**2 + qz**2))
    return a[:, 0], np.stack([a[:, 1], a[:, 2], yaw], axis=1)
