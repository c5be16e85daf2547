"""How good a sim run was: trajectory error and map scores against the world's raster (ground truth).

* ``ate_rmse_m``: absolute trajectory error, RMSE of the xy position error over matched stamps,
  with NO alignment (SLAM starts at the known spawn pose, so its frame is the world frame).
* ``map_precision``: share of the SLAM map's occupied cells that have a true wall within one cell.
* ``map_recall``: share of the true wall cells that have a SLAM occupied cell within one cell.
  True wall cells are the raster's occupied cells next to free space (its wall surface): the
  inside of a thick wall is seen by no lidar. Walls the robot never saw do count against recall.
* ``map_chamfer_m``: symmetric chamfer distance, the mean of the two directional mean distances
  (SLAM occupied -> nearest true wall cell, true wall surface -> nearest SLAM occupied) [m].

"Within one cell" means the 3x3 neighbourhood: distance between cell centres <= sqrt(2) cells of
the coarser of the two grids.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

import se2
from slam.evaluation import absolute_trajectory_error
from slam.map_io import GridMap


def ate_rmse_m(stamps: np.ndarray, poses: np.ndarray, truth_stamps: np.ndarray, truth_poses: np.ndarray) -> float:
    """RMSE [m] of the xy error of ``poses`` (N, 3) against the truth at the same stamps, no alignment.

    The loop samples the truth at every scan stamp, so stamps match exactly (1 ms tolerance);
    slam.evaluation.absolute_trajectory_error does the association. NaN when nothing matches.
    """
    if len(stamps) == 0 or len(truth_stamps) == 0:
        return float("nan")
    try:
        return absolute_trajectory_error(stamps, poses, truth_stamps, truth_poses, align=False, max_dt_s=1e-3)["rmse"]
    except ValueError:
        return float("nan")


def wall_surface(grid: GridMap) -> np.ndarray:
    """Occupied cells (H, W) bool with at least one free 4-neighbour."""
    occ = grid.occupied()
    free = grid.data == 0
    near_free = ndimage.binary_dilation(free, structure=ndimage.generate_binary_structure(2, 1))
    return occ & near_free


def map_scores(slam_map: GridMap, truth: GridMap) -> dict[str, float]:
    """``map_precision``, ``map_recall``, ``map_chamfer_m`` of a SLAM map against the true raster."""
    tol = np.sqrt(2.0) * max(slam_map.resolution, truth.resolution) + 1e-9
    est_xy = slam_map.cell_centers(slam_map.occupied())  # (K, 2)
    wall_xy = truth.cell_centers(truth.occupied())  # (M, 2) any wall cell, for precision
    surface_xy = truth.cell_centers(wall_surface(truth))  # (S, 2) the visible wall surface, for recall
    if len(est_xy) == 0 or len(surface_xy) == 0:
        return {"map_precision": 0.0, "map_recall": 0.0, "map_chamfer_m": float("inf")}
    d_est = _nearest(wall_xy, est_xy)
    d_true = _nearest(est_xy, surface_xy)
    return {
        "map_precision": float(np.mean(d_est <= tol)),
        "map_recall": float(np.mean(d_true <= tol)),
        "map_chamfer_m": float(0.5 * (d_est.mean() + d_true.mean())),
    }


def map_precision(slam_map: GridMap, truth: GridMap) -> float:
    """Share of the SLAM map's occupied cells with a true wall within one cell."""
    return map_scores(slam_map, truth)["map_precision"]


def map_recall(slam_map: GridMap, truth: GridMap) -> float:
    """Share of the true wall surface cells with a SLAM occupied cell within one cell."""
    return map_scores(slam_map, truth)["map_recall"]


def map_chamfer_m(slam_map: GridMap, truth: GridMap) -> float:
    """Symmetric chamfer distance between SLAM occupied cells and true wall cells [m]."""
    return map_scores(slam_map, truth)["map_chamfer_m"]


def _nearest(reference: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Euclidean distance [m] from each query point (K, 2) to the nearest reference point (M, 2)."""
    dist, _ = cKDTree(reference).query(query)
    return dist


def convergence_s(stamps: np.ndarray, poses: np.ndarray, truth: np.ndarray, tol_m: float = 0.2, tol_rad: float = 0.0872664626) -> float | None:
    """Seconds from the first scan until the estimate is within tol of the truth and stays there; None if never."""
    d = se2.relative(truth, poses)
    ok = (np.hypot(d[:, 0], d[:, 1]) <= tol_m) & (np.abs(d[:, 2]) <= tol_rad)
    if not len(ok) or not ok[-1]:
        return None
    bad = np.nonzero(~ok)[0]
    start = bad[-1] + 1 if len(bad) else 0
    return float(stamps[start] - stamps[0])


def localization_metrics(runner: Any, stamps: np.ndarray, poses: np.ndarray, truth: np.ndarray | None = None) -> dict:
    """metrics.json's localisation part: filter updates, particle counts, update cost, injections, whether
    the map matched (``map_mismatch``, ``map_mismatch_reason``: localization/map_match.py) and, with ground
    truth (N, 3) at ``stamps``, ATE, yaw RMS and the convergence time."""
    res = runner.results
    upd = [r for r in res if r.updated]
    counts = np.array([r.n_particles for r in res])
    cost = np.array([r.update_s for r in upd]) * 1e3
    metrics = {
        "filter_updates": len(upd),
        "particles": {"min": int(counts.min()), "median": float(np.median(counts)), "max": int(counts.max()),
                      "final": int(counts[-1])} if len(counts) else None,
        "update_ms": {"median": float(np.median(cost)), "p95": float(np.percentile(cost, 95)), "max": float(cost.max())} if len(cost) else None,
        "injected_particles": int(runner.amcl.pf.injected),
        "refined_fraction": float(np.mean([r.refined for r in res])) if res else 0.0,
        "map_mismatch": bool(runner.map_mismatch),
        "map_mismatch_reason": runner.map_mismatch_reason,
    }
    if truth is not None and len(stamps):
        metrics["ate_rmse_m"] = ate_rmse_m(stamps, poses, stamps, truth)
        d = se2.relative(truth, poses)
        metrics["yaw_rmse_deg"] = float(np.degrees(np.sqrt(np.mean(d[:, 2] ** 2))))
        metrics["converged_s"] = convergence_s(stamps, poses, truth)
    return metrics
