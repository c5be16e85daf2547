"""AMCL parameters with Nav2's names (nav2_amcl), so a ROS user can carry a tuning over.

``AmclConfig()`` is this project's tuning for the spider (a slow omnidirectional walker with a
5.5 Hz, 12 m lidar); ``AmclConfig.nav2_defaults()`` is Nav2's shipped parameter file
(nav2_bringup/params/nav2_params.yaml, amcl section) for comparison. Units: m, rad, s.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace


@dataclass(frozen=True)
class AmclConfig:
    """Every threshold of the filter, Nav2 names where they mean the same thing."""

    # particle filter (pf): KLD-sampling bounds and error (Fox 2003)
    min_particles: int = 500  # Nav2 500
    max_particles: int = 5000  # Nav2 2000; global localisation over a whole office needs more
    pf_err: float = 0.05  # KLD bound epsilon (Nav2 0.05)
    pf_z: float = 0.99  # upper standard-normal quantile of the KLD bound (Nav2 0.99)
    global_particles: int = 50000  # uniform spread of global localisation; KLD shrinks it at the first resample
    kld_cell_m: float = 0.5  # histogram bin for KLD and clustering (AMCL's pf_kdtree: 0.5 m)
    kld_cell_rad: float = 0.17453292519943295  # 10 deg (AMCL's pf_kdtree)
    resample_ess_ratio: float = 0.5  # resample when N_eff < ratio * N (Nav2 resamples every resample_interval)
    recovery_alpha_slow: float = 0.0  # AMCL's long-term fit average rate (Nav2 0.0 = no injection); ours: the lost detector below
    recovery_alpha_fast: float = 0.0  # AMCL's short-term fit average rate (Nav2 0.0); injection p = 1 - w_fast / w_slow
    recovery_candidates: int = 20000  # injected particles drawn from this many uniform poses by the scan's fit (0: uniform, AMCL)
    recovery_ratio: float = 0.8  # inject only once w_fast / w_slow < this (AMCL: 1.0); then p = 1 - w_fast / w_slow
    # lost detector (not in AMCL): the fraction of the scan's end points within lost_hit_m of a wall at the
    # estimate; below lost_hit_fraction for lost_after_s of updates, the filter re-initialises globally:
    # global_particles uniform over the free space joined to the current cloud (which keeps its chance if
    # the drop was clutter), weighed on that same scan. A momentary drop (people, a door) injects nothing.
    lost_hit_m: float = 0.1  # [m] an end point this close to an occupied cell is a hit (two 5 cm cells)
    lost_hit_fraction: float = 0.3  # low in any case below this (tracking in the twin: 0.95-1.0; a 5 m kidnap: 0.1-0.2)
    lost_hit_ratio: float = 0.85  # low also below this ratio of the running fraction while tracking (the loop
    #                               world's corridors fit a wrong pose 90 deg off with 0.7-0.85 of the beams)
    lost_hit_rate: float = 0.02  # rate of that running average per update (about 9 s at 5.5 updates/s); frozen while low
    lost_after_s: float = 1.5  # [s] of scans below the fraction before re-initialising; again after as long (0: off)
    # map match check (not in AMCL; map_match.py): reports, never acts. The map does not match the place when the
    # running median of the last mismatch_window hit fractions (within lost_hit_m) has not reached
    # mismatch_hit_fraction in the first mismatch_after_s and mismatch_min_updates filter updates
    mismatch_hit_fraction: float = 0.85  # matching maps in the twin: 0.95-1.0 within 4 s; wrong ones at most 0.58-0.77
    mismatch_after_s: float = 10.0  # [s] of scan time from the first update (0: off)
    mismatch_min_updates: int = 20
    mismatch_window: int = 5
    # motion model (Nav2 omni model, "nav2_amcl::OmniMotionModel"): variances per unit of motion
    alpha1: float = 0.2  # rotation noise from rotation
    alpha2: float = 0.2  # rotation noise from translation
    alpha3: float = 0.2  # translation noise from translation
    alpha4: float = 0.2  # translation noise from rotation
    alpha5: float = 0.2  # strafe noise from translation
    # sensor model (likelihood field, Thrun et al. ch. 6.4)
    z_hit: float = 0.5  # Nav2 0.5
    z_rand: float = 0.5  # Nav2 0.5
    sigma_hit: float = 0.2  # [m] (Nav2 0.2)
    laser_likelihood_max_dist: float = 2.0  # [m] distance-transform clip (Nav2 2.0)
    max_beams: int = 60  # beams used per scan, evenly spread (Nav2 60)
    laser_min_range: float = 0.15  # [m] (Nav2 -1: the sensor's)
    laser_max_range: float = 12.0  # [m] (Nav2 100; the RPLidar A1's 12 m)
    # update thresholds: the filter runs after this much motion (Nav2 0.25 m / 0.2 rad)
    update_min_d: float = 0.02  # [m] (the walker: 2.7 cm per scan at 0.15 m/s; every scan, so a bump shows at once)
    update_min_a: float = 0.02  # [rad]
    # scan-to-map refinement of the estimate (not in AMCL): an optional correlative search around the
    # tracked pose, then a continuous refinement, gated by the filter's estimate
    refine: bool = False  # off by default: see the README's measurement of what it buys
    refine_method: str = "field"  # "field": Gauss-Newton on the distance field (sub-cell); "icp": slam/refine.py's point-to-line ICP
    refine_prior_m: float = 0.1  # ICP's pull toward its start, m of residual per m (rad) of deviation (slam/refine.py)
    refine_search_m: float = 0.0  # correlative matcher (branch and bound) window before refining [m]; 0: no search
    refine_search_rad: float = 0.05  # its angular window [rad]
    refine_gate_m: float = 0.3  # a refined pose farther than this from the filter's is not trusted [m]
    refine_gate_rad: float = 0.2  # [rad]
    refine_min_inliers: float = 0.5  # fraction of points within 2 cells of a wall after refinement
    refine_surface_offset: float = 0.0  # wall surface inside an occupied cell: 0 centre, 0.5 the edge facing free space
    # the refined pose fused (pose_fusion.py, a Kalman filter over the matches; off: each scan's map match as is):
    # predicted by ICP against the last refine_local_scans scans (local_window.py; 0: by the odometry alone),
    # corrected by the map match with its information over refine_point_sigma_m^2
    refine_fuse: bool = False
    refine_local_scans: int = 10  # scans in the local window (Intel, first 3000 scans: 3 / 5 / 10 / 20 -> 1.19 / 1.17 / 1.04 / 1.20x SLAM)
    refine_point_sigma_m: float = 0.1  # [m] effective point-to-line noise of the map match (correlated points: >> range noise)
    fuse_trans_per_m: float = 0.01  # the prediction's noise: [m] per m moved
    fuse_rot_per_rad: float = 0.01  # [rad] per rad turned
    fuse_rot_per_m: float = 0.002  # [rad] per m moved
    fuse_trans_floor_m: float = 0.002  # [m] per scan
    fuse_rot_floor_rad: float = 0.0005  # [rad] per scan

    @classmethod
    def nav2_defaults(cls) -> "AmclConfig":
        """Nav2's shipped AMCL parameters (omni model, likelihood field), no refinement."""
        return cls(max_particles=2000, global_particles=2000, update_min_d=0.25, update_min_a=0.2, recovery_alpha_slow=0.0,
                   recovery_alpha_fast=0.0, recovery_ratio=1.0, recovery_candidates=0, laser_max_range=100.0, refine=False,
                   lost_after_s=0.0)

    @classmethod
    def for_carmen(cls) -> "AmclConfig":
        """CARMEN logs (Intel, MIT, Freiburg: SICK lasers to 25 m at 1 deg, wheel odometry): ours with the
        scan-to-map refinement on: a correlative search of +-0.1 m / +-0.05 rad, then ICP, fused over scans
        with ICP against the last 10 scans (Intel relations on the map spider slam built, whole log: fused
        0.0219 m = 1.30x SLAM's 0.0169; each scan's ICP alone 0.0263, distance-field 0.031, none 0.032;
        README), the log's range limits."""
        return cls(laser_min_range=0.1, laser_max_range=25.0, refine=True, refine_method="icp", refine_search_m=0.1,
                   refine_fuse=True)

    def with_(self, **changes: object) -> "AmclConfig":
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)
