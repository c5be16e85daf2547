"""SlamEngine: the scan-in, pose-out SLAM loop (preprocess -> local SLAM -> global SLAM).

Per scan: drop invalid ranges and de-skew with the current velocity (preprocess.py); match against
the active submap and maybe insert (local_slam.py); hand keyframes to the pose graph with loop
closure search (global_slam.py). Every scan keeps its pose relative to the latest keyframe, so
trajectory() gives each scan a pose in the optimised map frame. Runs in step: deterministic.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

import se2
from slam.config import FrontEndConfig, SlamConfig
from slam.correlative_matcher import discretize_scans, score_window
from slam.dither import turned_voxel_filter
from slam.global_slam import GlobalSlam
from slam.global_worker import GlobalWorker
from slam.local_slam import LocalSlam
from slam.map_io import GridMap
from slam.occupancy_map import occupancy_map
from slam.preprocess import scan_to_points


class ScanResult(NamedTuple):
    """What add_scan returns: the scan's current pose estimate in the map frame."""

    stamp: float
    pose: np.ndarray  # (3,) [m, m, rad]
    score: float  # correlative match score 0..1
    is_keyframe: bool


def window_scales(fe: FrontEndConfig, increment_cov: np.ndarray | None) -> tuple[float, float]:
    """(linear, angular) factors on the search window: window_sigmas std of the odometry increment.

    Like Cartographer's and kiss-icp's motion models, the window follows the uncertainty of the motion
    since the previous scan, so it stays the same size over a long walk at constant speed. 1 without a
    covariance. Translation uses the largest eigenvalue of the (x, y) block (frame-free, conservative).
    """
    if increment_cov is None:
        return 1.0, 1.0
    cov = np.asarray(increment_cov, dtype=float)
    sig_m = math.sqrt(max(float(np.linalg.eigvalsh(cov[:2, :2])[-1]), 0.0))
    sig_rad = math.sqrt(max(float(cov[2, 2]), 0.0))
    lo, hi, k = fe.min_window_scale, fe.max_window_scale, fe.window_sigmas
    return (min(max(k * sig_m / fe.linear_window_m, lo), hi), min(max(k * sig_rad / fe.angular_window_rad, lo), hi))


class SlamEngine:
    """2D lidar SLAM over one trajectory: add_scan() per revolution, trajectory()/occupancy_map() any time."""

    def __init__(self, config: SlamConfig | None = None, initial_pose: np.ndarray | None = None,
                 global_thread: bool = False) -> None:
        """global_thread: run global SLAM on a worker thread (slam/global_worker.py): the same trajectory,
        on two cores; add_scan's pose then uses the latest correction global SLAM has reached."""
        self.config = cfg = config or SlamConfig()
        self.local = LocalSlam(np.zeros(3) if initial_pose is None else np.asarray(initial_pose, dtype=float),
                               cfg.front_end, cfg.submap)
        self.glob = GlobalSlam(cfg.loop_closure)
        self._worker = GlobalWorker(self.glob) if global_thread else None
        self._keyframe_local: list[np.ndarray] = []  # local poses of the keyframes (the worker may lag behind)
        self._stamps: list[float] = []
        self._anchor: list[int] = []  # keyframe index each scan hangs off
        self._rel: list[np.ndarray] = []  # scan pose in the anchor keyframe's local frame
        self._map_points: list[np.ndarray] = []  # keyframe end points for the final map (body frame)
        self._map_sensors: list[np.ndarray] = []  # keyframe ray origins (2,) in the body frame
        self._last_global: np.ndarray | None = None
        self._finished = False
        self._prev_odom: tuple[float, np.ndarray] | None = None  # (stamp, odometry pose) of the last scan
        self.empty_scans = 0  # scans with fewer than 3 usable returns
        self.window_scale = (1.0, 1.0)  # (linear, angular) factor on the front end's search window, last scan

    @property
    def loop_closures(self) -> int:
        """Accepted loop-closure constraints (to submaps at least 6 m of travel back)."""
        self._sync()
        return self.glob.loop_closures

    def add_scan(self, scan, odom_pose: np.ndarray | None = None, odom_cov: np.ndarray | None = None) -> ScanResult:  # noqa: ANN001
        """Process one scan (.stamp, .angles, .ranges, .offsets); odometry pose (3,) at scan.stamp if any.

        odom_cov (3, 3): covariance of the odometry motion since the previous scan (the increment,
        not the covariance accumulated since the start; any frame: only its eigenvalues are used).
        It sizes the correlative search window (window_scales). A caller holding the cumulative
        covariance of a dead-reckoning filter gets the increment from se2.increment_cov.
        """
        cfg = self.config
        pre = cfg.preprocess
        if not cfg.use_odometry:
            odom_pose = None
        # deskew with the current velocity estimate, then downsample for matching and insertion
        offsets = getattr(scan, "offsets", None)
        sensor = getattr(scan, "sensor_pose", None)  # the laser in the body frame (CARMEN ROBOTLASER1); None: at the origin
        sensor = None if sensor is None or not np.any(sensor) else np.asarray(sensor, dtype=float)
        pts = scan_to_points(scan.angles, scan.ranges, offsets, pre.min_range_m, pre.max_range_m,
                             self._deskew_velocity(scan.stamp, odom_pose), sensor)
        sensor_xy = None if sensor is None else sensor[:2]
        self.empty_scans += len(pts) < 3  # nothing to match (all at max range, empty, NaN): the prediction is kept
        n = len(self._stamps)  # voxels turned per scan when dithered (slam/dither.py)
        match_pts = turned_voxel_filter(pts, pre.match_voxel_m, n, pre.voxel_dither_rad)
        insert_pts = turned_voxel_filter(pts, pre.insert_voxel_m, n, pre.voxel_dither_rad)
        self.window_scale = window_scales(cfg.front_end, odom_cov if odom_pose is not None else None)
        # local SLAM: scan-to-submap match, motion filter, submap insertion
        res = self.local.add(float(scan.stamp), match_pts, insert_pts, odom_pose, self.window_scale, sensor_xy)
        # global SLAM: keyframes become graph nodes, with loop closure search and periodic optimisation
        if res.is_keyframe:
            k = self.glob.add(res, match_pts) if self._worker is None else self._worker.add(res, match_pts)
            self._keyframe_local.append(res.local_pose.copy())
            self._map_points.append(insert_pts.astype(np.float32))
            self._map_sensors.append(np.zeros(2) if sensor_xy is None else sensor_xy)
        else:
            k = len(self._keyframe_local) - 1
        self._stamps.append(float(scan.stamp))
        self._anchor.append(k)
        rel = se2.relative(self._keyframe_local[k], res.local_pose)
        self._rel.append(rel)
        if self._worker is None:
            pose = se2.compose(self.glob.keyframe_pose(k), rel)
        else:  # global SLAM may not have this keyframe yet: its latest local -> global correction
            pose = se2.compose(self._worker.correction, res.local_pose)
        return ScanResult(float(scan.stamp), pose, float(res.score), bool(res.is_keyframe))

    def _sync(self) -> None:
        """Wait for the global SLAM worker (if any) to catch up, so ``glob`` may be read."""
        if self._worker is not None:
            self._worker.drain()

    def _deskew_velocity(self, stamp: float, odom_pose: np.ndarray | None) -> np.ndarray:
        """Body twist for de-skewing: from the odometry increment when there is odometry.

        (Added by the run loop's helper: de-skewing with the velocity of the last two matches
        feeds each match's error into the next scan and oscillates on the walking robot; the
        odometry twist is smooth. Without odometry the match velocity is used as before.)
        """
        vel = self.local.velocity
        if odom_pose is not None:
            odom_pose = np.asarray(odom_pose, dtype=float)
            if self._prev_odom is not None and stamp - self._prev_odom[0] > self.config.front_end.min_velocity_dt_s:
                vel = se2.relative(self._prev_odom[1], odom_pose) / (stamp - self._prev_odom[0])
            self._prev_odom = (float(stamp), odom_pose)
        return vel

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps (N,), poses (N, 3)) of every scan added, in the optimised map frame, in add order."""
        if not self._stamps:
            return np.zeros(0), np.zeros((0, 3))
        self._sync()
        kf = self.glob.keyframe_poses()
        return np.asarray(self._stamps), se2.compose(kf[np.asarray(self._anchor)], np.asarray(self._rel))

    def finish(self) -> None:
        """Final pose-graph optimisation (call once after the last scan)."""
        if self._worker is not None:
            self._worker.close()
        if not self._finished and self.glob.num_keyframes:
            self.glob.release_search_memory()
            self.glob.optimize(self.config.loop_closure.final_iterations)
        self._finished = True

    def occupancy_map(self, resolution_m: float | None = None) -> GridMap:
        """Occupancy map of all keyframe scans at their optimised poses (resolution: the map section's default)."""
        m = self.config.map
        self._sync()
        return occupancy_map(self.glob.keyframe_poses(), self._map_points, m.resolution_m if resolution_m is None else resolution_m,
                             m.hit_probability, m.free_probability, m.margin_m, m.max_logodds, self._map_sensors)

    def debug(self) -> dict:
        """Visualiser data: the grid the last scan was matched against and the search scores at its best theta."""
        lm = self.local.last_match
        self._sync()
        if not lm:
            return {"correlation_grid": None, "correlation_grid_origin": None, "resolution": None, "score_grid": None}
        sm = lm["submap"]
        res = sm.grid.resolution
        sm_global = self.glob.submap_pose(sm.index)
        origin = se2.transform_points(sm_global, sm.grid.origin[None, :])[0]
        win = int(np.ceil(lm["window_m"] / res))
        rows, cols = discretize_scans(lm["points"], lm["pose"], np.array([lm["pose"][2]]), lm["crop_origin"], res)
        return {
            "correlation_grid": sm.grid.prob,  # (H, W) probability, 0 = unknown; row 0 = lowest y
            "correlation_grid_origin": (float(origin[0]), float(origin[1])),  # map frame [m]
            "correlation_grid_yaw": float(sm_global[2]),  # grid axes vs map axes (about 0) [rad]
            "resolution": res,
            "score_grid": score_window(lm["levels0"], rows[0], cols[0], win),
            "submap_index": sm.index,
            "loop_closures": self.glob.loop_closures,
            "constraints": self.glob.constraints,
            "rejected_closures": self.glob.rejected_closures,
        }
