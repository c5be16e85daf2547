"""Rerun view of localisation: the particle cloud and the estimate on the map being localised on.

An observer of the loop's state stream (``stream.attach(LocalizationViz(...))``): each new
``Snapshot.localization`` (a spider.estimators.localization_runner.LocalizationView), at most every
``period_s`` of robot time, logs ``world/localization/particles`` (points, brighter = heavier),
``world/localization/estimate`` (an arrow along the heading) and ``world/localization/covariance``
(the 2-sigma ellipse of the position); the map goes to ``world/localization/map`` once, static.
Uses the Rerun recording already open (spider.observers.viz.RerunViewer's), or opens one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

Z_M = 0.03  # height the cloud is drawn at [m] (above the map, below the body)


def covariance_ellipse(mean_xy: np.ndarray, cov_xy: np.ndarray, sigmas: float = 2.0, n: int = 48) -> np.ndarray:
    """Points (n + 1, 2) of the ``sigmas`` ellipse of a 2D Gaussian (closed)."""
    vals, vecs = np.linalg.eigh(0.5 * (cov_xy + cov_xy.T))
    a = np.linspace(0.0, 2 * np.pi, n + 1)
    circle = np.stack([np.cos(a), np.sin(a)], axis=1) * sigmas * np.sqrt(np.maximum(vals, 0.0))
    return mean_xy + circle @ vecs.T


def particle_colors(weights: np.ndarray) -> np.ndarray:
    """(N, 3) uint8: dim red for light particles, bright yellow for the heaviest."""
    w = weights / max(float(weights.max()), 1e-300)
    s = np.sqrt(w)[:, None]
    return (np.array([150, 30, 30]) * (1 - s) + np.array([255, 230, 40]) * s).astype(np.uint8)


class LocalizationViz:
    """Logs the localisation view of the loop's snapshots to Rerun."""

    def __init__(self, grid: Any = None, rrd_path: str | Path | None = None, period_s: float = 0.5,
                 max_points: int = 5000) -> None:
        import rerun as rr

        self.rr = rr
        if rrd_path is not None:
            rr.init("spider", spawn=False)
            rr.save(str(rrd_path))
            rr.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.period_s, self.max_points = period_s, max_points
        self._last_stamp: float | None = None
        self._next_t = -np.inf
        self.logged = 0
        if grid is not None:
            self.log_map(grid)

    def log_map(self, grid: Any) -> None:
        rr = self.rr
        data = np.ascontiguousarray(grid.data.astype(np.int8))
        h, w = data.shape
        rr.log("world/localization/map", rr.GridMap(
            data=data.tobytes(), format=rr.components.ImageFormat(width=w, height=h, color_model="L", channel_datatype="U8"),
            cell_size=float(grid.resolution), translation=[float(grid.origin[0]), float(grid.origin[1]), -0.002],
            colormap=rr.components.Colormap.RvizMap), static=True)

    def publish(self, snap: Any) -> None:
        view = getattr(snap, "localization", None)
        if view is None or view.stamp == self._last_stamp or snap.t < self._next_t:
            return
        self._last_stamp, self._next_t = view.stamp, snap.t + self.period_s
        self.log_view(snap.t, view)

    def log_view(self, t: float, view: Any) -> None:
        """Log one LocalizationView at robot time ``t`` [s]."""
        rr = self.rr
        rr.set_time("robot_time", duration=float(t))
        p, w = view.particles, view.weights
        if len(p) > self.max_points:  # the heaviest ones
            keep = np.argsort(-w)[: self.max_points]
            p, w = p[keep], w[keep]
        rr.log("world/localization/particles",
               rr.Points3D(np.column_stack([p[:, :2], np.full(len(p), Z_M)]), colors=particle_colors(w), radii=0.01))
        x, y, yaw = (float(v) for v in view.pose)
        rr.log("world/localization/estimate", rr.Arrows3D(origins=[[x, y, Z_M]], vectors=[[0.3 * np.cos(yaw), 0.3 * np.sin(yaw), 0.0]],
                                                          colors=[(40, 200, 255)], radii=0.015))
        ell = covariance_ellipse(np.array([x, y]), np.asarray(view.cov)[:2, :2])
        rr.log("world/localization/covariance", rr.LineStrips3D([np.column_stack([ell, np.full(len(ell), Z_M)])],
                                                                 colors=[(40, 200, 255)], radii=0.005))
        self.logged += 1

    def close(self) -> None:
        pass
