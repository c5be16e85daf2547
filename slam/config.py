"""SLAM configuration: one frozen dataclass per subsystem, units in the field names, two presets.

Each part takes its own section (LocalSlam: front_end and submap; GlobalSlam: loop_closure; the final
map: map), so every default lives here once; only the engine sees the whole SlamConfig.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np


@dataclass(frozen=True)
class PreprocessConfig:
    """Scan -> points: range gate, de-skew, voxel filters."""

    min_range_m: float = 0.15
    max_range_m: float = 12.0
    match_voxel_m: float = 0.05  # downsampling for scan matching
    insert_voxel_m: float = 0.025  # downsampling for submap insertion / the final map
    # > 0: each scan's voxels are turned by a quasi-random angle in [0, this) (slam/dither.py), so a straight
    # wall does not sit at the same phase to the voxels scan after scan (a bias, not noise); 0 = body-frame voxels
    voxel_dither_rad: float = 0.0


@dataclass(frozen=True)
class FrontEndConfig:
    """Local SLAM: real-time correlative search + point-to-line ICP refinement, motion filter."""

    resolution_m: float = 0.05
    linear_window_m: float = 0.2  # correlative search half-width around the prediction
    angular_window_rad: float = np.deg2rad(10.0)
    search_depth: int = 3  # branch-and-bound levels (2^depth cells at the top)
    prior_sigma_m: float = 0.5  # Gaussian motion prior multiplied into the correlative score
    prior_sigma_rad: float = np.deg2rad(20.0)
    refine_iterations: int = 8
    velocity_window_s: float = 0.5  # baseline of the constant-velocity estimate (0: the last two scans)
    fast_path_ratio: float = 0.0  # > 0: try refinement from the prediction first, keep it if its score >= ratio * running score
    velocity_window_scans: int = 0  # > 0: predict the mean motion per scan over this many scans (stamps ignored)
    translation_weight: float = 0.1  # pull of the refinement towards the motion prediction
    rotation_weight: float = 0.1
    keyframe_distance_m: float = 0.15  # motion filter
    keyframe_angle_rad: float = np.deg2rad(3.0)
    keyframe_time_s: float = 5.0
    # with an odometry covariance of the motion since the previous scan, each window is scaled to
    # window_sigmas standard deviations of that increment, clipped to [min, max] times its size above
    window_sigmas: float = 3.0
    min_window_scale: float = 0.5
    max_window_scale: float = 3.0
    # odometry can lag or slip (MIT CSAIL's under-reports fast turns): when the constant-velocity
    # prediction is farther than this fraction of the window from the odometry one, search there too
    second_prior_window_fraction: float = 0.5
    second_prior_min_gain: float = 0.0  # ... and keep its match only if it scores this much more
    # no constant-velocity search after a gap longer than this since the last scan (a velocity from poses
    # seconds apart is no prediction: the hospital log starts with a 163 s gap); MIT and Intel unchanged
    max_velocity_age_s: float = 2.0
    score_smoothing: float = 0.1  # weight of the newest match in the running score the fast path compares with
    crop_margin_m: float = 1.0  # extra around the scan in the max-grid crop of the submap, reused while the scan stays inside
    min_velocity_dt_s: float = 1e-3  # shorter baselines give no velocity (de-skew, constant-velocity prediction)
    # refinement (ICP) from the search's optimum may move at most this many search windows; farther, it slid
    # along a degenerate direction (corridor) and the optimum is kept (the hospital log: 1.65 m in one scan)
    max_refine_shift: float = 1.0
    # a match farther than this from the odometry prediction is rejected and the odometry prediction kept.
    # Loose on purpose: MIT CSAIL's odometry is stale for scans at a time, and its correct matches differ
    # from it by up to 0.71 m and 70 deg per scan; a wrong match (a corridor, a runaway velocity) by metres
    odometry_gate_m: float = 1.0
    odometry_gate_rad: float = np.deg2rad(90.0)
    # a translation direction constrained by fewer scan points than this (eigenvalue of the sum of surface
    # normals n n^T at the match) is degenerate: the odometry's component along it is kept
    degenerate_min_points: float = 5.0
    # online odometry scale calibration (slam/odometry_scale.py): the odometry increment is scaled per axis
    # (body x, y, heading) by a least-squares fit over well-constrained matches (at least
    # odometry_scale_min_points along the axis), evidence fading over odometry_scale_decay_m of travel
    # (radians turned for heading; 0 = off), applied once odometry_scale_min_support_m (rad for heading) of evidence is in, by at most
    # odometry_scale_max_correction. Degenerate stretches (corridors) then carry the calibrated odometry
    odometry_scale_decay_m: float = 0.0
    odometry_scale_min_points: float = 20.0
    odometry_scale_min_support_m: float = 2.0
    odometry_scale_min_support_rad: float = 1.0
    odometry_scale_max_correction: float = 0.3
    odometry_scale_heading: bool = True  # False: the heading scale is not learned (factor 1)
    # > 0: each new submap's grid is turned by a quasi-random angle in [-this/2, this/2) and shifted by a
    # quasi-random fraction of a cell (slam/dither.py): an axis-aligned grid along a straight corridor put
    # its walls at one phase to the cells in every submap and turned each match's heading the same way
    # (the spider's plain corridors: ~0.2 deg per 60 m); 0 = submaps axis-aligned in the local frame
    submap_grid_dither_rad: float = 0.0


@dataclass(frozen=True)
class SubmapConfig:
    """Submaps: probability grids of consecutive keyframes (Cartographer-style hit/miss odds)."""

    scans_per_submap: int = 30  # keyframes inserted into each of the two active submaps before it is finished
    hit_probability: float = 0.55
    miss_probability: float = 0.49
    min_probability: float = 0.12
    max_probability: float = 0.95


@dataclass(frozen=True)
class LoopClosureConfig:
    """Global SLAM: node-to-finished-submap search and the pose graph schedule."""

    every_n_nodes: int = 2  # search for constraints on every n-th keyframe
    max_distance_m: float = 15.0  # finished submaps whose centre is within this of the node
    max_submaps_per_node: int = 3
    min_score: float = 0.5  # branch-and-bound acceptance (mean uint8 probability / 255)
    global_min_score: float = 0.55  # acceptance for submaps more than loop_min_travel_m of travel back
    loop_min_travel_m: float = 6.0
    # overlap-aware acceptance of loop closures: a scan that reaches past the submap's known cells (long
    # range in a big building) scores low on all its points; such a candidate is searched down to
    # overlap_search_min_score and accepted if the points on known cells (at least min_overlap of them)
    # score overlap_min_score on average. 0 = off.
    overlap_search_min_score: float = 0.0
    overlap_min_score: float = 0.65
    min_overlap: float = 0.5
    robust_kernel: str = "cauchy"  # on loop-closure edges: 'huber' or 'cauchy' (redescends: false matches fade)
    robust_delta: float = 3.0  # [sigmas]
    # after each optimisation, loop edges still this many sigmas off are switched off, the graph is solved
    # again without them, and each one switched off is checked again: back on if it now agrees
    outlier_sigmas: float = 10.0
    base_linear_window_m: float = 0.3  # window grows with the distance travelled since the submap
    linear_window_per_m: float = 0.05
    max_linear_window_m: float = 5.0
    base_angular_window_rad: float = np.deg2rad(4.0)
    angular_window_per_m: float = np.deg2rad(0.3)
    max_angular_window_rad: float = np.deg2rad(30.0)
    # the normal tier's windows grow with the drift since the nearest optimised closure (slam/drift_bound.py: back
    # along the chain to a keyframe closed against some submap, across, along the chain to this one), not with
    # the whole chain: a building walked round and round is closed every few metres, its drift stays small.
    # The candidate radius keeps the chain. False = the chain
    window_from_closures: bool = False
    search_depth: int = 6
    search_voxel_m: float = 0.1  # scan downsampling for the branch-and-bound stage (refinement uses all points)
    refine_translation_weight: float = 0.05  # pull of the loop match's ICP refinement towards the lattice optimum
    refine_rotation_weight: float = 0.05
    refine_iterations: int = 10
    cache_submaps: int = 1024  # precomputed max-grids kept in memory (LRU): every submap of Intel (393) fits ...
    cache_mb: float = 256.0  # ... and at most this much of them (a big building's submaps are large)
    # a keyframe's searches (the normal ones, the guided ones) run their branch-and-bound on up to this many
    # threads at once (slam/loop_closure.search_many: the same results as one after the other); 1 = in step
    search_threads: int = 2
    optimize_every_n_nodes: int = 100
    optimize_iterations: int = 4
    final_iterations: int = 30
    intra_sigma_m: float = 0.02  # node-in-submap constraints from local SLAM
    intra_sigma_rad: float = np.deg2rad(0.5)
    odom_sigma_m: float = 0.03  # consecutive-node constraints from local SLAM
    odom_sigma_rad: float = np.deg2rad(0.8)
    loop_sigma_m: float = 0.05
    loop_sigma_rad: float = np.deg2rad(1.4)
    # a node-to-submap constraint constrains a translation direction fully only if at least this many of the
    # node's points lie on lines across it (slam/degeneracy.constraint_information); fewer scale its
    # information down: a match along a featureless corridor does not pin the axis. 0 = off
    full_information_points: float = 20.0
    # wide loop search (slam/loop_cluster.py): the drift bound since the last accepted loop closure (travel
    # back along the chain to it, across it, and along the chain to the submap, at linear_window_per_m)
    # may grow past max_linear_window_m; such submaps are also searched in a region of up to this size
    # (clipped to the submap's grid), wide_searches_per_node of them per searched keyframe. 0 = off
    wide_max_linear_window_m: float = 0.0
    wide_searches_per_node: int = 1
    wide_min_window_m: float = 0.0  # the wide tier searches submaps whose drift-bound window is at least this
    # hypothesis-guided verification: the submaps nearest where the newest pool member puts the keyframe are
    # searched in a small window, wide_guided_per_node of them per searched keyframe
    wide_guided_per_node: int = 2
    wide_guided_hypotheses: int = 1  # ... for each of the newest this many pool members
    wide_guided_window_m: float = 1.0
    wide_guided_window_rad: float = np.deg2rad(5.0)
    # a wide match enters the cluster pool at this score (lower than global_min_score: the vote verifies it;
    # on the hospital's returns right matches score 0.43-0.49, the best wrong ones 0.37-0.41)
    wide_min_score: float = 0.42
    # a wide match is trusted only in a cluster of wide_min_cluster pairwise consistent ones (the same map
    # correction within wide_consistency_m / _rad plus wide_consistency_per_m of the chain between them) on
    # two submaps, spread over wide_min_spread_m of travel; candidates leave the pool after wide_pool_travel_m
    wide_min_cluster: int = 3
    # ... and, together, they must pin both translation directions with at least this many loop
    # constraints' worth of information (a cluster along one corridor may all have slid to a look-alike)
    wide_min_information: float = 1.0
    wide_min_spread_m: float = 1.0
    wide_consistency_m: float = 0.3
    wide_consistency_rad: float = np.deg2rad(2.0)
    wide_consistency_per_m: float = 0.01
    wide_pool_travel_m: float = 30.0
    # the "two submaps" must share no keyframe (two active submaps hold the same scans: one piece of evidence;
    # slam/loop_cluster.independent_submaps); False = any two submaps (before Dec 17)
    wide_disjoint_submaps: bool = True
    # a trusted cluster enters the graph with plain (not robust) edges for one solve of this many iterations:
    # the robust kernel would weigh a correct 40 m correction as an outlier against a graph that thinks it
    # drifted little; once solved, the edges are robust like every other closure
    wide_solve_iterations: int = 20
    # ... only for a correction above this (Intel: 56 of its 74 clusters move the map by centimetres; their
    # robust edges wait for the next periodic optimisation instead of a 20-iteration solve each)
    wide_solve_min_m: float = 0.3
    wide_solve_min_rad: float = np.deg2rad(2.0)
    # place recognition (slam/place_recognition.py) chooses which submaps the wide tier searches: each keyframe
    # (every every_n_nodes-th) gets a Scan Context descriptor of the local cloud within place_window_m of travel
    # on both sides (rings x sectors up to place_max_range_m), once the robot is place_window_m past it; the
    # place_prefilter nearest old keyframes by ring key get the full distance, and the finished submaps of
    # the best ones (distance <= place_max_distance, inside the drift bound) are wide-searched,
    # place_searches_per_node of them. 0 = off
    place_searches_per_node: int = 0
    place_window_m: float = 5.0
    place_rings: int = 20
    place_sectors: int = 60
    place_max_range_m: float = 20.0
    place_prefilter: int = 50
    place_max_distance: float = 1.0
    place_seed_window_m: float = 0.0  # > 0: search around the descriptor's pose (old keyframe + its yaw), not the whole bound
    place_seed_window_rad: float = np.deg2rad(10.0)
    place_min_score: float = 0.0  # > 0: a place-chosen match joins the pool at this score (else wide_min_score)
    place_min_window_m: float = 0.0  # only old places whose drift bound is at least this (the normal tier covers the rest)
    place_min_travel_m: float = 0.0  # ... and only after this much travel since the last accepted loop closure


@dataclass(frozen=True)
class MapConfig:
    """The final occupancy map (occupancy_map.py): inverse sensor model over all keyframe scans."""

    resolution_m: float = 0.05
    hit_probability: float = 0.8
    free_probability: float = 0.35
    margin_m: float = 0.5  # around the outermost end point
    max_logodds: float = 8.0  # clamp (|log odds| <= 8: p in [0.0003, 0.9997])


@dataclass(frozen=True)
class SlamConfig:
    """Everything the engine needs; presets for our robot and for the CARMEN datasets."""

    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)
    front_end: FrontEndConfig = field(default_factory=FrontEndConfig)
    submap: SubmapConfig = field(default_factory=SubmapConfig)
    loop_closure: LoopClosureConfig = field(default_factory=LoopClosureConfig)
    map: MapConfig = field(default_factory=MapConfig)
    use_odometry: bool = True  # ignore odom_pose when False (the --no-odometry flag)

    def to_dict(self) -> dict:
        """Plain nested dict (for the effective config saved with a run)."""
        return asdict(self)

    @classmethod
    def for_lidar_360(cls) -> "SlamConfig":
        """Our robot: RPLidar A1-like, 360 deg, 5.5 Hz, 0.15-12 m, no wheel odometry, slow walking."""
        return cls(
            # voxels and submap grids dithered: the twin's buildings are axis-aligned and walked along their walls
            preprocess=PreprocessConfig(min_range_m=0.15, max_range_m=12.0, voxel_dither_rad=np.pi / 2),
            # the gait's odometry is commanded motion (slip: -3 % forward, -4 % turns): calibrated online
            front_end=FrontEndConfig(linear_window_m=0.25, angular_window_rad=np.deg2rad(15.0), odometry_scale_decay_m=30.0,
                                     submap_grid_dither_rad=np.pi / 2),
        )

    @classmethod
    def for_carmen(cls) -> "SlamConfig":
        """The CARMEN benchmark logs: 180 deg SICK lasers with wheel odometry."""
        return cls(
            preprocess=PreprocessConfig(min_range_m=0.1, max_range_m=25.0),
            # odometry of these logs is stale for several scans at a time (MIT: 0 motion, then a jump),
            # so the search window covers a full inter-scan rotation (up to ~15 deg at 5 Hz)
            # (the full search runs only when refinement from the prediction scores below 0.9 of the running score)
            # (velocity over 0.5 s; MIT without odometry is better with 0.25 s, Intel with odometry worse)
            # (no online odometry scale and no dithered grids here: both help generated corridors, both cost the
            # hospital: 0.134 -> 0.279 m with the distance scale, 1.05 -> 7.9 m with dithering; docs/slam.md)
            front_end=FrontEndConfig(linear_window_m=0.3, angular_window_rad=np.deg2rad(23.0), fast_path_ratio=0.9),
            # 25 m beams reach past a submap's known cells in big buildings (the hospital): overlap-aware acceptance
            # wide loop search: a big building's loops come back tens of metres off (the hospital: 7-48 m)
            # place recognition picks the submaps the wide tier searches (the hospital's 4409 s pass and final return)
            loop_closure=LoopClosureConfig(overlap_search_min_score=0.35, wide_max_linear_window_m=60.0,
                                           place_searches_per_node=2, place_seed_window_m=4.0, place_min_score=0.36,
                                           place_min_window_m=5.0, window_from_closures=True),
        )

    @classmethod
    def for_carmen_no_odometry(cls) -> "SlamConfig":
        """The CARMEN logs by scan matching alone (--no-odometry): motion predicted per scan, not per second.

        Intel's stamps go backwards 631 times and jump by up to 3.5 s at an even scan rate (its motion
        per scan does not grow with the stamp gap), so a per-second velocity overshoots. (A wide re-search
        without motion prior on a score drop did not help either log and hurt Intel: not used.)
        """
        base = cls.for_carmen()
        return base.with_changes(use_odometry=False, front_end=replace(base.front_end, velocity_window_scans=2))

    def with_changes(self, **sections) -> "SlamConfig":
        """Copy with whole sections or fields replaced: cfg.with_changes(use_odometry=False)."""
        return replace(self, **sections)
