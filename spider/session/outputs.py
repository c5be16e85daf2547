"""What a run leaves in ``--out DIR`` (DESIGN.md): map, trajectories (TUM), trajectory.png, config.json, metrics.json.

``trajectory.tum``: SLAM pose of every mapped scan after the final optimisation (stamp = scan
stamp); ``odometry.tum``: gait odometry (world frame) at every scan stamp; ``ground_truth.tum``
(sim): the true body pose at every scan stamp. Poses are SE(2) written as TUM 3D lines
(z = 0, yaw as a quaternion about z). ``trajectory.png``: the SLAM trajectory, the odometry and (sim)
the true trajectory over the SLAM map (spider/session/trajectory_figure.py; none when nothing was mapped).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from slam.map_io import GridMap, write_map
from slam.tum import write_tum
from spider.session import metrics as M

MAP_RESOLUTION_M = 0.05


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    return str(value)


def json_text(data: Any, indent: int | None = 2) -> str:
    """Strict JSON text: NaN/inf as null (strict readers reject NaN), numpy values as plain numbers.

    The one JSON writer of the project's outputs (files here, one-object benchmark prints in scripts/).
    """
    def clean(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if isinstance(v, float) and not math.isfinite(v):
            return None
        return v

    return json.dumps(clean(json.loads(json.dumps(data, default=_json_default))), indent=indent, allow_nan=False)


def write_json(path: Path, data: dict) -> None:
    """``json_text(data)`` to ``path`` with a final newline."""
    path.write_text(json_text(data) + "\n")


def write_outputs(out_dir: Path, *, slam_stamps: np.ndarray, slam_poses: np.ndarray, slam_map: GridMap | None,
                  scan_stamps: np.ndarray, odom_poses: np.ndarray, truth_poses: np.ndarray | None,
                  truth_map: GridMap | None, run_metrics: dict, config: dict) -> dict:
    """Write every output file; returns the full metrics (with ATE and map scores in the sim)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_tum(out_dir / "trajectory.tum", slam_stamps, slam_poses)
    write_tum(out_dir / "odometry.tum", scan_stamps, odom_poses)
    metrics = dict(run_metrics)
    if slam_map is not None:
        write_map(out_dir / "map.yaml", slam_map)
    if truth_poses is not None:
        write_tum(out_dir / "ground_truth.tum", scan_stamps, truth_poses)
        metrics["ate_rmse_m"] = M.ate_rmse_m(slam_stamps, slam_poses, scan_stamps, truth_poses)
        metrics["odometry_ate_rmse_m"] = M.ate_rmse_m(scan_stamps, odom_poses, scan_stamps, truth_poses)
    if truth_map is not None and slam_map is not None:
        metrics.update(M.map_scores(slam_map, truth_map))
    write_figure(out_dir / "trajectory.png", slam_map, truth_map, slam_poses, odom_poses, truth_poses, metrics, config)
    write_json(out_dir / "config.json", config)
    write_json(out_dir / "metrics.json", metrics)
    return metrics


def write_figure(path: Path, slam_map: GridMap | None, truth_map: GridMap | None, slam_poses: np.ndarray,
                 odom_poses: np.ndarray, truth_poses: np.ndarray | None, metrics: dict, config: dict) -> Path | None:
    """``trajectory.png`` (spider/session/trajectory_figure.py); None, and no file, when nothing was mapped."""
    from spider.session import trajectory_figure

    if slam_map is None:
        return None
    numbers = f"{metrics.get('sim_s', 0):.0f} s, walked {metrics.get('distance_m') or 0:.1f} m"
    if metrics.get("ate_rmse_m") is not None:
        numbers += f", ATE {metrics['ate_rmse_m']:.3f} m"
    if metrics.get("map_precision") is not None:
        numbers += f", map precision {metrics['map_precision']:.2f}"
    if metrics.get("interrupted"):
        numbers += f", stopped by {metrics['interrupted']}"
    where = f"{config['world']} world" if config.get("world") else str(config.get("backend", "robot"))
    title = f"{where}, {numbers}: {trajectory_figure.legend(truth_poses is not None)}"
    pic = trajectory_figure.render(slam_map, truth_map, slam_poses, odom_poses, truth_poses, title)
    pic.save(path)
    return path
