"""Local SLAM: pose extrapolation, scan-to-submap matching, motion filter, active submaps.

Per scan: predict the pose (odometry increment, else constant velocity), search the older active
submap with the real-time correlative matcher (branch-and-bound, correlative_matcher.py) in a small
window around the prediction (and, when odometry and constant velocity disagree, around both),
refine with point-to-line ICP against the submap's cell means (refine.py); if the motion filter
passes, insert the scan into the active submaps. The hand-off to global SLAM is LocalResult.
Fast path (fast_path_ratio > 0, odometry only): refine straight from the prediction and skip the
search while the score holds up (Cartographer's default front end has no correlative search).
Without odometry on logs whose stamps jump (Intel: backwards 631 times, gaps of seconds at an even
scan rate), velocity_window_scans > 0 predicts the mean motion per scan instead of per second.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np

import se2
from slam.config import FrontEndConfig, SubmapConfig
from slam.correlative_matcher import match, max_grid_levels, score_pose, to_uint8
from slam.degeneracy import constrained_axes, remap_degenerate
from slam.dither import rotate_information, submap_frame
from slam.odometry_scale import OdometryScale
from slam.refine import normal_information, refine_pose
from slam.submap import Submap


class LocalResult(NamedTuple):
    """One scan after local SLAM (poses in the local frame)."""

    stamp: float
    local_pose: np.ndarray  # (3,)
    score: float  # correlative score against the matched submap (0..1), 1 for the first scan
    is_keyframe: bool
    inserted_into: tuple[int, ...]  # submap indices the scan went into (keyframes only)
    new_submap: Submap | None  # a submap started by this scan
    finished_submap: Submap | None  # a submap finished by this scan


class LocalSlam:
    """Front end over one trajectory; see the module docstring."""

    def __init__(self, initial_pose: np.ndarray, front_end: FrontEndConfig | None = None,
                 submap: SubmapConfig | None = None) -> None:
        self.cfg = fe = front_end or FrontEndConfig()
        sm = submap or SubmapConfig()
        self.pose = np.asarray(initial_pose, dtype=float).copy()
        self.resolution = fe.resolution_m
        self.linear_window_m, self.angular_window_rad = fe.linear_window_m, fe.angular_window_rad
        self.search_depth, self.refine_iterations = fe.search_depth, fe.refine_iterations
        self.translation_weight, self.rotation_weight = fe.translation_weight, fe.rotation_weight
        self.kf_dist, self.kf_angle, self.kf_time = fe.keyframe_distance_m, fe.keyframe_angle_rad, fe.keyframe_time_s
        self.half = max(sm.scans_per_submap // 2, 1)
        self.grid_kwargs = dict(p_hit=sm.hit_probability, p_miss=sm.miss_probability,
                                p_min=sm.min_probability, p_max=sm.max_probability)
        self.prior_sigma_m, self.prior_sigma_rad = fe.prior_sigma_m, fe.prior_sigma_rad
        self.velocity_window_s = fe.velocity_window_s
        self.velocity_window_scans = fe.velocity_window_scans
        self.step_twist = np.zeros(3)  # mean motion per scan over the last velocity_window_scans [m, m, rad]
        self._steps: deque = deque()  # recent matched poses (step mode)
        self._history: deque = deque()
        self._levels_key: tuple[int, int] | None = None
        self._levels_cache = np.zeros((1, 0, 0), dtype=np.uint8)
        self._levels_box = (0, 0, 0, 0)
        self.fast_path_ratio = fe.fast_path_ratio
        self._score_ref: float | None = None
        self.fast_matches = 0
        self.refine_rejected = 0  # refinements that walked off (see _walked_off)
        self.degenerate = 0  # matches where a direction was taken from the odometry (see _odometry_along_degenerate)
        self.last_information = np.zeros(2)  # eigenvalues of the last match's normal information [points]
        self._last_info = np.zeros((2, 2))  # ... the matrix (local frame)
        self.odometry_scale = (OdometryScale(fe.odometry_scale_decay_m, fe.odometry_scale_min_support_m,
                                             fe.odometry_scale_min_support_rad, fe.odometry_scale_max_correction,
                                             heading=fe.odometry_scale_heading)
                               if fe.odometry_scale_decay_m > 0 else None)
        self.odometry_fallbacks = 0  # matches that disagreed with the odometry beyond the gate (see add)
        self._kf_empty = False
        self.velocity = np.zeros(3)  # body twist [m/s, m/s, rad/s]
        self.active: list[Submap] = []
        self.num_submaps = 0
        self._stamp: float | None = None
        self._odom: np.ndarray | None = None
        self._kf_pose: np.ndarray | None = None
        self._kf_stamp = -np.inf
        self.last_match: dict = {}

    def predict(self, stamp: float, odom_pose: np.ndarray | None) -> np.ndarray:
        """Prior pose at ``stamp``: last pose moved by the odometry increment or the velocity."""
        if odom_pose is not None and self._odom is not None:
            inc = se2.relative(self._odom, odom_pose)
            return se2.compose(self.pose, inc if self.odometry_scale is None else self.odometry_scale.apply(inc))
        return self.predict_velocity(stamp)

    def predict_velocity(self, stamp: float) -> np.ndarray:
        """Constant-velocity prior at ``stamp`` (the last pose if time did not advance; per scan in step mode)."""
        if self.velocity_window_scans > 0:
            return se2.compose(self.pose, se2.exp(self.step_twist))
        if self._stamp is None or stamp <= self._stamp:
            return self.pose.copy()
        return se2.compose(self.pose, se2.exp(self.velocity * (stamp - self._stamp)))

    def add(self, stamp: float, match_points: np.ndarray, insert_points: np.ndarray,
            odom_pose: np.ndarray | None = None, window_scale: tuple[float, float] = (1.0, 1.0),
            sensor_xy: np.ndarray | None = None) -> LocalResult:
        """Localise one preprocessed scan (sensor-frame points) and maybe insert it.

        window_scale: (linear, angular) factors on the correlative search window (engine.window_scales).
        sensor_xy: the rays' origin in the body frame (default: the body origin).
        """
        prior = self.predict(stamp, odom_pose)
        score = 1.0
        if self.active and len(match_points) >= 3:
            # fast path only on an odometry prior: a constant-velocity guess is not trusted without a search
            pose, score = self._fast_match(self.active[0], prior, match_points) if odom_pose is not None else (None, 0.0)
            if pose is None:
                pose, score = self._match(self.active[0], prior, match_points, window_scale)
            # odometry can lag or slip (MIT CSAIL's under-reports fast turns): when the constant-velocity
            # prior disagrees with it by more than a fraction of the window, search there too and keep the better
            fresh = self._stamp is not None and stamp - self._stamp <= self.cfg.max_velocity_age_s
            alt = self.predict_velocity(stamp) if odom_pose is not None and fresh else None
            if alt is not None:
                d = se2.relative(prior, alt)
                f = self.cfg.second_prior_window_fraction
                if math.hypot(d[0], d[1]) > f * self.linear_window_m or abs(d[2]) > f * self.angular_window_rad:
                    pose2, score2 = self._match(self.active[0], alt, match_points, window_scale)
                    if score2 > score + self.cfg.second_prior_min_gain:
                        pose, score = pose2, score2
            if odom_pose is not None and self._beyond_gate(prior, pose):
                pose = prior  # the odometry prediction: the match disagrees with it far beyond its uncertainty
                self.odometry_fallbacks += 1
                self._calibrate(odom_pose, pose, None)
            elif odom_pose is not None:
                pose = self._odometry_along_degenerate(self.active[0], match_points, prior, pose)
                self._calibrate(odom_pose, pose, self._last_info)
            prior = pose
            a = self.cfg.score_smoothing
            self._score_ref = score if self._score_ref is None else (1.0 - a) * self._score_ref + a * score
        self._update_velocity(stamp, prior)
        self.pose, self._stamp = prior, stamp
        if odom_pose is not None:
            self._odom = np.asarray(odom_pose, dtype=float)
        # a keyframe after an empty one as soon as there is something to insert (else the submap stays blank)
        keyframe = self._motion_filter(stamp) or (self._kf_empty and len(insert_points) >= 3)
        inserted, new, finished = (), None, None
        if keyframe:
            self._kf_pose, self._kf_stamp = self.pose.copy(), stamp
            self._kf_empty = len(insert_points) < 3
            if not self.active or self.active[-1].num_scans >= self.half:
                frame = submap_frame(self.pose, self.num_submaps, self.cfg.submap_grid_dither_rad, self.resolution)
                new = Submap(self.num_submaps, frame, self.resolution, **self.grid_kwargs, keep_heading=True)
                self.num_submaps += 1
                self.active.append(new)
            for sm in self.active:
                sm.insert(self.pose, insert_points, sensor_xy)
            inserted = tuple(sm.index for sm in self.active)
            if self.active[0].num_scans >= 2 * self.half:
                finished = self.active.pop(0)
                finished.finish()
        return LocalResult(stamp, self.pose.copy(), score, keyframe, inserted, new, finished)

    def _update_velocity(self, stamp: float, pose: np.ndarray) -> None:
        """Body twist over the last ``velocity_window_s`` of matched poses (constant-curvature fit).

        A baseline of several scans keeps one match's error from feeding the next prediction and
        de-skew (a two-pose estimate oscillates on a rotating-head lidar).
        """
        if self.velocity_window_scans > 0:
            self._steps.append(pose.copy())
            if len(self._steps) > self.velocity_window_scans + 1:
                self._steps.popleft()
            n = len(self._steps) - 1
            self.step_twist = se2.log(se2.relative(self._steps[0], pose)) / n if n else np.zeros(3)
        if self._history and stamp <= self._history[-1][0]:
            self._history.clear()  # time went backwards (CARMEN logs): restart the estimate
        self._history.append((stamp, pose.copy()))
        while len(self._history) > 2 and stamp - self._history[1][0] >= self.velocity_window_s:
            self._history.popleft()
        t0, p0 = self._history[0]
        if stamp - t0 > self.cfg.min_velocity_dt_s:
            self.velocity = se2.log(se2.relative(p0, pose)) / (stamp - t0)

    def _odometry_along_degenerate(self, submap: Submap, points: np.ndarray, odom_prior: np.ndarray,
                                   pose: np.ndarray) -> np.ndarray:
        """The match's position with its component along poorly constrained directions taken from the odometry.

        Zhang et al. 2016 (degeneracy in optimisation-based state estimation): along a direction that fewer
        than ``degenerate_min_points`` scan points constrain (a featureless corridor's axis) the match only
        repeats the prior's guess or sticks to the last scan; the odometry knows better.
        """
        info, _ = normal_information(submap.grid, points, se2.relative(submap.local_pose, pose))  # submap axes
        info = rotate_information(info, float(submap.local_pose[2]))  # -> local axes (the submap's grid may be turned)
        self._last_info = info
        self.last_information = np.linalg.eigvalsh(info)
        out, n = remap_degenerate(pose, odom_prior, info, self.cfg.degenerate_min_points)
        self.degenerate += n
        return out

    def _calibrate(self, odom_pose: np.ndarray, pose: np.ndarray, info: np.ndarray | None) -> None:
        """Feed the odometry scale calibration one scan: raw odometry increment vs matched increment.

        info None: the match was not kept (gate): no axis counts (and the next scan's neither).
        """
        if self.odometry_scale is None or self._odom is None:
            return
        constrained = (np.zeros(3, dtype=bool) if info is None
                       else constrained_axes(info, float(self.pose[2]), self.cfg.odometry_scale_min_points))
        self.odometry_scale.update(se2.relative(self._odom, odom_pose), se2.relative(self.pose, pose), constrained)

    def _beyond_gate(self, odom_prior: np.ndarray, pose: np.ndarray) -> bool:
        d = se2.relative(odom_prior, pose)
        return bool(math.hypot(d[0], d[1]) > self.cfg.odometry_gate_m or abs(d[2]) > self.cfg.odometry_gate_rad)

    def _motion_filter(self, stamp: float) -> bool:
        if self._kf_pose is None:
            return True
        d = se2.relative(self._kf_pose, self.pose)
        return bool(math.hypot(d[0], d[1]) > self.kf_dist or abs(d[2]) > self.kf_angle
                    or stamp - self._kf_stamp > self.kf_time)

    def _levels(self, submap: Submap, pts_grid: np.ndarray, margin: int) -> tuple[np.ndarray, np.ndarray]:
        """Max-grid levels of a crop of the submap around ``pts_grid`` (K, 2) and the crop's origin.

        The crop (with crop_margin_m extra) is reused until the submap changes or the scan leaves it.
        """
        grid, res = submap.grid, submap.grid.resolution
        h, w = grid.prob.shape
        lo = np.floor((pts_grid.min(axis=0) - grid.origin) / res).astype(int) - margin
        hi = np.floor((pts_grid.max(axis=0) - grid.origin) / res).astype(int) + margin + 1
        key = (submap.index, submap.num_scans)
        box = self._levels_box
        if not (self._levels_key == key and lo[0] >= box[0] and lo[1] >= box[1] and hi[0] <= box[2] and hi[1] <= box[3]):
            extra = int(self.cfg.crop_margin_m / res)
            c0, r0 = max(lo[0] - extra, 0), max(lo[1] - extra, 0)
            c1, r1 = min(hi[0] + extra, w), min(hi[1] + extra, h)
            self._levels_key, self._levels_box = key, (c0, r0, c1, r1)
            self._levels_cache = max_grid_levels(to_uint8(grid.prob[r0:r1, c0:c1]), self.search_depth)
        c0, r0 = self._levels_box[:2]
        return self._levels_cache, grid.origin + np.array([c0, r0]) * res

    def _fast_match(self, submap: Submap, prior_local: np.ndarray, points: np.ndarray):
        """Refinement straight from the prediction (Cartographer's default front end), kept only if its
        score reaches ``fast_path_ratio`` of the running score; else (None, 0) and the full search runs."""
        if self.fast_path_ratio <= 0 or self._score_ref is None:
            return None, 0.0
        grid = submap.grid
        prior = se2.relative(submap.local_pose, prior_local)
        refined = refine_pose(grid, points, prior, prior, self.translation_weight, self.rotation_weight,
                              self.refine_iterations)
        if self._walked_off(prior, refined, self.linear_window_m, self.angular_window_rad):
            return None, 0.0
        score = score_pose(grid.prob, grid.origin, grid.resolution, points, refined)
        if score < self.fast_path_ratio * self._score_ref:
            return None, 0.0
        self.fast_matches += 1
        return se2.compose(submap.local_pose, refined), score

    def _walked_off(self, start: np.ndarray, refined: np.ndarray, lin: float, ang: float, count: bool = True) -> bool:
        """Refinement is a local correction: one that moved farther than max_refine_shift (in search windows)
        slid along a degenerate direction (a corridor, glass) and is not kept (counted)."""
        d = se2.relative(start, refined)
        k = self.cfg.max_refine_shift
        off = bool(math.hypot(d[0], d[1]) > k * lin or abs(d[2]) > k * ang)
        self.refine_rejected += off and count
        return off

    def _match(self, submap: Submap, prior_local: np.ndarray, points: np.ndarray, window_scale: tuple[float, float]):
        """Correlative search + refinement against ``submap``; returns (local pose, score)."""
        grid = submap.grid
        prior = se2.relative(submap.local_pose, prior_local)
        lin, ang = self.linear_window_m * window_scale[0], self.angular_window_rad * window_scale[1]
        res = grid.resolution
        margin = int(math.ceil(lin / res)) + (1 << self.search_depth) + 2
        levels, crop_origin = self._levels(submap, se2.transform_points(prior, points), margin)
        result = match(levels, crop_origin, res, points, prior, lin, ang, 0.0, self.prior_sigma_m, self.prior_sigma_rad)
        start = result.pose if result.found else prior
        refined = refine_pose(grid, points, start, prior, self.translation_weight, self.rotation_weight,
                              self.refine_iterations)
        # a refinement far from the lattice optimum slid, unless it came back to the prediction: the
        # search's coarse lattice can lean along a weakly constrained direction (a half-circle sector
        # looking down a corridor-like room lands 0.1-0.15 m behind), refinement pulled to the prior corrects it
        if self._walked_off(start, refined, lin, ang, count=False) and self._walked_off(prior, refined, lin, ang):
            refined = start  # the lattice optimum: the search found it inside the window
        self.last_match = {"submap": submap, "levels0": levels[0], "crop_origin": crop_origin,
                           "points": points, "pose": result.pose, "window_m": lin}
        return se2.compose(submap.local_pose, refined), result.score
