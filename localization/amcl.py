"""Monte Carlo localisation on a saved map (AMCL's split): motion model -> sensor model -> filter -> refine.

Per scan (robot-frame end points with the odometry pose at the scan's stamp):
  1. accumulate the odometry since the last filter update; below update_min_d / update_min_a the
     filter does not run and the estimate follows the odometry (as AMCL's odom -> map transform);
  2. otherwise move the particles (motion_model.py), weigh them with max_beams end points
     (likelihood_field.py), cluster the cloud (clustering.py: the estimate is the heaviest
     cluster's mean, with its covariance), check for being lost, and resample when N_eff drops
     (particle_filter.py, KLD-sized);
  3. lost: the fraction of the beams within lost_hit_m of a wall at the estimate, below
     lost_hit_fraction or below lost_hit_ratio of its running value for lost_after_s, re-initialises
     globally on that scan (uniform particles beside the cloud). The same fraction tells whether the
     map matches the place at all (map_match.py: never high in the first mismatch_after_s ->
     ``map_check.mismatch``, reported, nothing changed). Unlike AMCL's w_slow / w_fast
     injection, which reacts to a dip of the mean likelihood, a momentary misfit (people, clutter)
     injects nothing: on the Intel log the AMCL rule made false jumps (0.265 m relations error);
  4. refine (optional): a correlative search (slam/correlative_matcher.py, optional) and a continuous
     refinement of the whole scan against the map (scan_refine.py: distance-field Gauss-Newton or
     ICP) from the tracked pose (the last refined pose moved by the odometry), gated by the filter;
     optionally (refine_fuse) the tracked pose is predicted by ICP against the last scans
     (local_window.py) and corrected by the map match in a Kalman step (pose_fusion.py): the map
     match's half-cell jitter, not the motion, is what the estimate then loses.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from localization.clustering import Cluster
from localization.config import AmclConfig
from localization.free_space import FreeSpace
from localization.likelihood_field import LikelihoodField, subsample_beams
from localization.motion_model import OmniMotionModel
from localization.particle_filter import ParticleFilter
from localization.local_window import LocalWindow
from localization.map_match import MapMatchCheck
from localization.pose_fusion import OdometryNoise, correct, predict
from localization.scan_refine import FieldRefiner, MapRefiner
from slam.correlative_matcher import match, max_grid_levels, to_uint8

REFINE_METHODS = ("field", "icp")
import se2
from slam.map_io import GridMap


class Estimate(NamedTuple):
    """The localiser's answer for one scan."""

    stamp: float
    pose: np.ndarray  # (3,) best estimate (refined when the refinement is trusted) [m, m, rad]
    filter_pose: np.ndarray  # (3,) heaviest cluster's mean
    cov: np.ndarray  # (3, 3) of the heaviest cluster
    n_particles: int
    n_clusters: int
    updated: bool  # the filter ran on this scan
    refined: bool  # the pose is the scan-to-map refinement
    fit: float  # scan fit of the cloud (0..1)
    update_s: float  # wall time of the sensor update (0 when it did not run) [s]
    hits: float = 0.0  # fraction of the scan's end points on a wall at the filter's estimate (the lost detector's input)
    relocalized: bool = False  # the lost detector re-initialised the filter on this scan


class Amcl:
    """Localiser over one map. ``set_pose`` or ``global_localization`` first, then ``add_scan`` per scan."""

    def __init__(self, grid: GridMap, config: AmclConfig | None = None, seed: int = 0) -> None:
        self.config = cfg = config or AmclConfig()
        self.grid = grid
        self.rng = np.random.default_rng(seed)
        self.field = LikelihoodField(grid, cfg.z_hit, cfg.z_rand, cfg.sigma_hit, cfg.laser_likelihood_max_dist,
                                     cfg.laser_max_range)
        self.free = FreeSpace(grid)
        self.motion = OmniMotionModel(cfg.alpha1, cfg.alpha2, cfg.alpha3, cfg.alpha4, cfg.alpha5)
        self.pf = ParticleFilter(self.free, self.rng, cfg.min_particles, cfg.max_particles, cfg.pf_err, cfg.pf_z,
                                 cfg.kld_cell_m, cfg.kld_cell_rad, cfg.resample_ess_ratio, cfg.recovery_alpha_slow,
                                 cfg.recovery_alpha_fast, cfg.recovery_ratio)
        if cfg.refine_method not in REFINE_METHODS:
            raise ValueError(f"refine_method must be one of {', '.join(REFINE_METHODS)}, got {cfg.refine_method!r}")
        self.refiner = None
        if cfg.refine:
            self.refiner = (FieldRefiner(grid, self.field.distance_m) if cfg.refine_method == "field"
                            else MapRefiner(grid, self.field.distance_m, surface_offset=cfg.refine_surface_offset, prior_weight=cfg.refine_prior_m))
        self._levels = None
        if cfg.refine and cfg.refine_search_m > 0:  # max-grids of the map blurred by a cell, for the correlative search
            prob = np.exp(-0.5 * (self.field.distance_m.astype(np.float64) / grid.resolution) ** 2)
            self._levels = max_grid_levels(to_uint8(prob), 3)
        self._odom_filter: np.ndarray | None = None  # odometry at the last filter update
        self._odom_last: np.ndarray | None = None  # odometry at the last scan
        self._force = True  # run the filter on the next scan regardless of motion
        self._filter_pose = np.zeros(3)
        self._tracked: np.ndarray | None = None  # last trusted refined pose
        self._tracked_cov: np.ndarray | None = None  # its covariance (refine_fuse)
        self._window = LocalWindow(cfg.refine_local_scans) if cfg.refine_fuse and cfg.refine_local_scans > 0 else None
        self._odom_noise = OdometryNoise(cfg.fuse_trans_per_m, cfg.fuse_rot_per_rad, cfg.fuse_rot_per_m,
                                         cfg.fuse_trans_floor_m, cfg.fuse_rot_floor_rad)
        self._best: Cluster | None = None
        self._n_clusters = 0
        self.updates = 0
        self.relocalizations = 0  # global re-initialisations by the lost detector
        self._low_since: float | None = None  # stamp since which the scan fits the estimate badly
        self._hits = 0.0
        self._hits_ref: float | None = None  # running hit fraction while the fit is good
        self.map_check = MapMatchCheck(cfg.mismatch_hit_fraction, cfg.mismatch_after_s, cfg.mismatch_min_updates,
                                       cfg.mismatch_window, cfg.lost_hit_m)  # does the map match at all (reports only)
        self.latest: Estimate | None = None

    # ---- (re)initialisation ----------------------------------------------------------------
    def set_pose(self, pose: np.ndarray, cov: np.ndarray | None = None, odom: np.ndarray | None = None) -> None:
        """Start around a known pose (Nav2's initial_pose / RViz's 2D pose estimate); default 0.25 m, 0.25 rad.

        ``odom``: the odometry pose (3,) when the robot was there (default: at the last scan).
        """
        pose = np.asarray(pose, dtype=float)
        if not self.free.contains(pose[:2]):
            raise ValueError(f"initial pose ({pose[0]:.3f}, {pose[1]:.3f}) is not on a free cell of the map "
                             f"(map x {self.grid.origin[0]:.2f}..{self.grid.origin[0] + self.grid.shape[1] * self.grid.resolution:.2f}, "
                             f"y {self.grid.origin[1]:.2f}..{self.grid.origin[1] + self.grid.shape[0] * self.grid.resolution:.2f} m)")
        cov = np.diag([0.25**2, 0.25**2, 0.25**2]) if cov is None else np.asarray(cov, dtype=float)
        self.pf.init_gaussian(pose, cov)
        self._filter_pose, self._tracked = pose.copy(), pose.copy()
        self._low_since = self._hits_ref = None
        self._reference(odom)
        self._force = True

    def _reference(self, odom: np.ndarray | None) -> None:
        """The odometry at which the new particles hold: only motion after it moves them."""
        if odom is not None:
            self._odom_filter = self._odom_last = np.asarray(odom, dtype=float)
        else:
            self._odom_filter = self._odom_last

    def global_localization(self, odom: np.ndarray | None = None) -> None:
        """Forget the pose: particles uniform over the free space (Nav2's reinitialize_global_localization)."""
        self.pf.init_uniform(self.config.global_particles)
        self._tracked = None
        self._low_since = self._hits_ref = None
        self._reference(odom)
        self._force = True

    # ---- one scan ---------------------------------------------------------------------------
    def add_scan(self, stamp: float, points: np.ndarray, odom: np.ndarray) -> Estimate:
        """Process one scan: end points (K, 2) in the robot frame, odometry pose (3,) at its stamp."""
        cfg = self.config
        odom = np.asarray(odom, dtype=float)
        if len(self.pf.particles) == 0:
            raise RuntimeError("call set_pose or global_localization before add_scan")
        if self._odom_filter is None:
            self._odom_filter = self._odom_last = odom
        step = se2.relative(self._odom_last, odom)  # odometry since the last scan (robot frame)
        self._odom_last = odom
        since = se2.relative(self._odom_filter, odom)
        moved = math.hypot(since[0], since[1]) >= cfg.update_min_d or abs(since[2]) >= cfg.update_min_a
        ranges = np.hypot(points[:, 0], points[:, 1]) if len(points) else np.zeros(0)
        pts = points[(ranges >= cfg.laser_min_range) & (ranges <= cfg.laser_max_range)]
        updated, update_s, relocalized = False, 0.0, False
        if moved or self._force:
            t0 = time.perf_counter()
            # predict with the odometry since the last update, weigh, resample when needed, cluster
            self.pf.particles = self.motion.move(self.pf.particles, self._odom_filter, odom, self.rng)
            self._odom_filter = odom
            beams = subsample_beams(pts, cfg.max_beams)
            if len(beams):
                self.pf.weigh(self.field.log_likelihood(self.pf.particles, beams), len(beams), self.field.best)
            self._best, self._n_clusters = self.pf.best_cluster()
            lost = self._lost(float(stamp), beams)
            if len(beams):
                self.map_check.update(float(stamp), self._hits)
            if lost:
                # lost: spread particles over the whole map beside the cloud and weigh them on this scan
                self.pf.add_uniform(cfg.global_particles)
                if len(beams):
                    self.pf.weigh(self.field.log_likelihood(self.pf.particles, beams), len(beams), self.field.best)
                self._best, self._n_clusters = self.pf.best_cluster()
                self._tracked, relocalized = None, True
                self.relocalizations += 1
            self._filter_pose = self._best.mean
            score = (lambda poses: self.field.log_likelihood(poses, beams)) if len(beams) else None
            self.pf.maybe_resample(score, cfg.recovery_candidates, len(beams))
            update_s = time.perf_counter() - t0
            updated, self._force = True, False
            self.updates += 1
        else:
            self._filter_pose = se2.compose(self._filter_pose, step)
        pose, refined = self._filter_pose, False
        if self.refiner is not None and len(pts) >= 10:
            start = se2.compose(self._tracked, step) if self._tracked is not None else self._filter_pose
            if not self._near(start, self._filter_pose):
                start, self._tracked = self._filter_pose, None
            fusing = cfg.refine_fuse and self._tracked is not None and self._tracked_cov is not None
            if fusing:
                pred, pred_cov = predict(self._tracked, self._tracked_cov, step, self._odom_noise)
                local = self._window.match(pts, pred) if self._window is not None else None
                if local is not None and self._near(local[0], pred):  # the motion from the last scans, not the odometry
                    pred = local[0]
                start = pred
            if self._levels is not None:
                found = match(self._levels, np.asarray(self.grid.origin[:2], dtype=float), self.grid.resolution,
                              subsample_beams(pts, 180), start, cfg.refine_search_m, cfg.refine_search_rad)
                if found.found:
                    start = found.pose
            out, inliers = self.refiner.refine(pts, start)
            if inliers >= cfg.refine_min_inliers and self._near(out, self._filter_pose):
                cov = None
                if cfg.refine_fuse:  # the match's covariance, then (tracking) fused with the odometry's prediction
                    info = self.refiner.information(pts, out) / cfg.refine_point_sigma_m**2 + np.diag([1e-6, 1e-6, 1e-6])
                    if fusing:
                        out, cov = correct(pred, pred_cov, out, info)
                    else:
                        cov = np.linalg.inv(info)
                pose, refined = out, True
                self._tracked, self._tracked_cov = out, cov
                if self._window is not None:
                    self._window.add(pts, out)
            else:
                self._tracked = None
                if self._window is not None:
                    self._window.clear()
        best = self._best
        cov = best.cov if best is not None else np.zeros((3, 3))
        self.latest = Estimate(float(stamp), np.asarray(pose, dtype=float), np.asarray(self._filter_pose, dtype=float),
                               cov, len(self.pf.particles), self._n_clusters, updated, refined, self.pf.fit, update_s,
                               self._hits, relocalized)
        return self.latest

    def _lost(self, stamp: float, beams: np.ndarray) -> bool:
        """True when the scan (the filter's beams) has fitted the estimate badly for lost_after_s (then the clock restarts)."""
        cfg = self.config
        self._hits = hits = self.field.hit_fraction(self._best.mean, beams, cfg.lost_hit_m)
        ref = self._hits_ref
        low = hits < cfg.lost_hit_fraction or (ref is not None and hits < cfg.lost_hit_ratio * ref)
        if cfg.lost_after_s <= 0 or not low:
            self._hits_ref = hits if ref is None else ref + cfg.lost_hit_rate * (hits - ref)
            self._low_since = None
            return False
        if self._low_since is None:
            self._low_since = stamp
        if stamp - self._low_since < cfg.lost_after_s:
            return False
        self._low_since = stamp
        return True

    def _near(self, a: np.ndarray, b: np.ndarray) -> bool:
        d = se2.relative(b, a)
        return math.hypot(d[0], d[1]) <= self.config.refine_gate_m and abs(d[2]) <= self.config.refine_gate_rad
