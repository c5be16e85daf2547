"""The CARMEN preset on a building it has never seen, the CI part: the generated log is real CARMEN, and SLAM holds.

The whole suite (rings, ACES-like blocks, Killian-like large rings, long corridors) is
scripts/bench_slam_carmen_stress.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import se2
from slam import carmen
from slam.evaluation import read_relations
from spider_eval import carmen_stress as cs
from spider_sim.worlds.buildings import _Raster
from spider_sim.worlds.carmen_plans import KINDS, plan, small_ring
from spider_eval.stress import clearance_m


def test_the_ray_caster_gives_the_distance_to_the_wall_face():
    p = _Raster(10.0, 6.0)
    p.frame(0.0, 0.0, 10.0, 6.0)  # walls 0.2 m thick inside the rectangle: faces at x = 0.2, 9.8, y = 0.2, 5.8
    from spider_sim.worlds.buildings import Building

    b = Building(name="box", kind="box", seed=0, grid=p.grid((3.0, 2.0)), spawn=(3.0, 2.0, 0.0), route=np.zeros((1, 2)))
    r = cs.cast_scan(b, np.array([3.0, 2.0, 0.0]), np.array([0.0, math.pi / 2, math.pi, -math.pi / 2, math.atan2(3.8, 6.8)]))
    assert np.allclose(r[:4], [6.8, 3.8, 2.8, 1.8], atol=1e-6)
    assert r[4] == pytest.approx(math.hypot(6.8, 3.8), abs=0.08)  # the corner cell
    assert np.isinf(cs.cast_scan(b, np.array([3.0, 2.0, 0.0]), np.array([0.0]), max_range_m=5.0))[0]


@pytest.mark.parametrize("robotlaser", [False, True])
def test_the_carmen_reader_reads_the_generated_log(tmp_path, robotlaser):
    b = small_ring()
    spec = cs.LogSpec(seed=1, speed_mps=1.0, beams=361 if robotlaser else 181, robotlaser=robotlaser,
                      odometry=cs.OdometryError(distance_scale=0.97), max_route_m=15.0)
    log = cs.generate(b, spec)
    path = cs.write_log(log, tmp_path / "x.log")
    scans, odom = carmen.load_log(path)
    assert len(scans) == len(log.stamps) and len(odom) == len(log.odom_stamps)
    assert np.allclose([s.stamp for s in scans], log.stamps, atol=1e-6)
    assert np.allclose(np.array([s.odom_pose for s in scans]), log.odom, atol=1e-5)
    assert np.allclose(scans[0].angles, np.linspace(-math.pi / 2, math.pi / 2, spec.beams), atol=1e-6)
    ranges = np.array([s.ranges for s in scans])
    gone = log.ranges >= cs.MAX_RANGE_M
    assert np.array_equal(np.isnan(ranges), gone) and 0.003 < gone.mean() < 0.03  # dropouts read as no return
    assert np.allclose(ranges[~gone], log.ranges[~gone], atol=1e-3)
    if robotlaser:
        assert np.allclose(scans[0].sensor_pose, cs.LASER_OFFSET, atol=1e-5) and scans[0].max_range_m == cs.MAX_RANGE_M
    else:
        assert scans[0].sensor_pose is None
    # the ranges are the plan seen from the laser's true pose, within the noise
    laser = se2.compose(log.truth[5], cs.LASER_OFFSET if robotlaser else np.zeros(3))
    true = cs.cast_scan(b, laser, log.angles)
    ok = ~gone[5]
    assert np.std(log.ranges[5][ok] - true[ok]) == pytest.approx(0.01, abs=0.004)
    # the odometry runs 3 % short of the truth
    walked = np.hypot(*np.diff(log.truth[:, :2], axis=0).T).sum()
    assert np.hypot(*np.diff(log.odom[:, :2], axis=0).T).sum() == pytest.approx(0.97 * walked, rel=0.01)


@pytest.mark.parametrize("seed", range(4))
def test_generated_plans_are_drivable_and_come_back(seed):
    b = plan(seed)
    assert b.kind == KINDS[seed]
    again = plan(seed)
    assert np.array_equal(b.grid.data, again.grid.data) and np.array_equal(b.route, again.route)
    poses, _ = cs.drive(b.route, b.spawn[2], 1.0)
    assert clearance_m(b, poses[::10, :2]).min() > 0.4  # the robot never scrapes a wall
    assert np.hypot(*(poses[-1, :2] - b.route[-1])) < 0.15
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[::50, :2], axis=0).T))])
    xy = poses[::50, :2]
    near = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1)) < 1.5
    assert (near & (np.abs(s[:, None] - s[None]) > 40.0)).any()  # a revisit after 40 m of travel


def test_relations_are_the_true_relative_poses(tmp_path):
    b = small_ring()
    log = cs.generate(b, cs.LogSpec(seed=2, speed_mps=1.0, beams=181, robotlaser=False, odometry=cs.OdometryError()))
    local, revisit = cs.relation_pairs(log)
    assert len(local) > 50 and len(revisit) > 50
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(log.truth[:, :2], axis=0).T))])
    assert np.all(np.abs(s[revisit[:, 1]] - s[revisit[:, 0]]) > 20.0)
    t1, t2, rel = read_relations(cs.write_relations(log, tmp_path / "x.relations", revisit))
    i = np.searchsorted(log.stamps, t1[0] - 1e-7)
    j = np.searchsorted(log.stamps, t2[0] - 1e-7)
    assert np.allclose(se2.relative(log.truth[i], log.truth[j]), rel[0], atol=1e-5)


def test_the_carmen_preset_closes_a_ring_with_metres_of_odometry_drift(tmp_path):
    """A 20 x 12 m block, 1.15 laps at 1 m/s: the odometry (4 % short, 2 % over-turning, a heading creep)
    comes back metres off; SLAM, read from the written CARMEN file as `spider slam` does, closes the loop:
    centimetres on the revisit relations, no wall drawn twice."""
    b = small_ring()
    spec = cs.LogSpec(seed=3, speed_mps=1.0, beams=181, robotlaser=True,
                      odometry=cs.OdometryError(distance_scale=0.96, turn_scale=1.02, heading_bias_rad_per_m=np.deg2rad(0.1)))
    made = cs.make_log(3, tmp_path, building=b, log_spec=spec)
    row = cs.run_slam(made)
    assert row["odometry_revisit_trans_mean"] > 1.5  # the drift a loop closure has to take out
    assert row["revisit_trans_mean"] < 0.03 and row["revisit_trans_max"] < 0.10
    assert row["trans_mean"] < 0.03 and row["ate_m"] < 0.10
    assert row["map_precision"] > 0.95 and row["ghost_wall_share"] < 0.01


def _corridor_log(tmp_path, drift_scale: float = 0.96):  # noqa: ANN001, ANN202
    """A 60..100 m corridor between two rooms (plan seed 3), there and back at 1 m/s, odometry 4 % short."""
    b = plan(3, "corridor")
    spec = cs.LogSpec(seed=3, speed_mps=1.0, beams=361, robotlaser=False,
                      odometry=cs.OdometryError(distance_scale=drift_scale, turn_scale=1.01, heading_bias_rad_per_m=np.deg2rad(0.05)))
    return cs.make_log(3, tmp_path, building=b, log_spec=spec)


def _front_end_heading_error_deg(made: dict, config, up_to_m: float) -> float:  # noqa: ANN001
    """Worst heading error [deg] of the front end alone (loop closure off) over the first up_to_m of travel."""
    from dataclasses import replace

    from slam import SlamEngine

    log = made["synthetic"]
    engine = SlamEngine(config.with_changes(loop_closure=replace(config.loop_closure, every_n_nodes=10**9)))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(log.truth[:, :2], axis=0).T))])
    worst = 0.0
    for i, scan in enumerate(carmen.load_log(made["log"])[0]):
        if s[i] > up_to_m:
            break
        engine.add_scan(scan, odom_pose=scan.odom_pose)
        truth = se2.relative(log.start, log.truth[i])
        worst = max(worst, abs(math.degrees(se2.wrap(engine.local.pose[2] - truth[2]))))
    return worst


def test_dithered_grids_hold_the_180_deg_front_ends_heading_down_an_axis_aligned_corridor(tmp_path):
    """Walls parallel to the submap grid's axes, scan after scan, turn every match the same way: 1.0 deg over
    the generated corridor's first 90 m with for_carmen()'s axis-aligned grids. Dithered voxels and submap
    grids (slam/dither.py, the spider preset's) keep it under 0.5 deg for the CARMEN front end too. They are
    not in for_carmen(): with them the hospital's loop closures went wrong (docs/slam.md)."""
    from dataclasses import replace

    from slam import SlamConfig

    made = _corridor_log(tmp_path)
    cfg = SlamConfig.for_carmen()
    dithered = cfg.with_changes(preprocess=replace(cfg.preprocess, voxel_dither_rad=np.pi / 2),
                                front_end=replace(cfg.front_end, submap_grid_dither_rad=np.pi / 2))
    aligned = _front_end_heading_error_deg(made, cfg, 90.0)
    turned = _front_end_heading_error_deg(made, dithered, 90.0)
    assert turned < 0.5 and turned < 0.7 * aligned


def test_a_corridor_there_and_back_is_carried_by_the_calibrated_odometry(tmp_path):
    """Along the corridor's axis scan matching knows little (25 m of range in a 65 m corridor, a door recess
    every 6-12 m): for_carmen() takes the raw odometry there, 4 % short: relations 0.10 m, the far room
    0.4 m off. The online distance scale (slam/odometry_scale.py; translation only, <= 10 %) learns the 4 % where
    matching holds and carries it down the corridor. Not in for_carmen(): it cost the hospital (docs/slam.md)."""
    from dataclasses import replace

    from slam import SlamConfig

    made = _corridor_log(tmp_path)
    cfg = SlamConfig.for_carmen()
    scaled = cfg.with_changes(front_end=replace(cfg.front_end, odometry_scale_decay_m=30.0, odometry_scale_heading=False,
                                                odometry_scale_max_correction=0.1))
    raw = cs.run_slam(made)
    row = cs.run_slam(made, config=scaled)
    assert row["odometry_ate_m"] > 1.0
    assert raw["ate_m"] > 0.25  # the preset: the far room off by the odometry's 4 %
    got = {k: (round(raw[k], 4), round(row[k], 4)) for k in ("ate_m", "trans_mean", "revisit_trans_mean", "ghost_wall_share_aligned")}
    assert raw["trans_mean"] > 0.06, got  # the preset: 0.10 m relations, 0.41 m ATE, 3 % ghost walls
    assert row["ate_m"] < 0.6 * raw["ate_m"] and row["ate_m"] < 0.25, got  # the variant: 0.013 m, 0.18 m, none
    assert row["trans_mean"] < 0.03 and row["revisit_trans_mean"] < 0.04, got
    assert row["ghost_wall_share_aligned"] < 0.01 and row["map_precision_aligned"] > 0.8, got


def test_the_odometry_scale_can_learn_distance_only_and_at_most_ten_percent():
    """odometry_scale_heading=False (the field the CARMEN variant uses): distance (x, y) is calibrated, not
    the turns, and by at most odometry_scale_max_correction."""
    from dataclasses import replace

    from slam import SlamConfig
    from slam.local_slam import LocalSlam
    from slam.odometry_scale import OdometryScale

    fe = replace(SlamConfig.for_carmen().front_end, odometry_scale_decay_m=30.0, odometry_scale_heading=False,
                 odometry_scale_max_correction=0.1)
    cal = LocalSlam(np.zeros(3), fe).odometry_scale
    assert isinstance(cal, OdometryScale)
    both = np.array([True, True, True])
    for _ in range(200):  # 5 m straight, odometry 4 % short
        cal.update(np.array([0.024, 0.0, 0.0]), np.array([0.025, 0.0, 0.0]), both)
    for _ in range(4):  # quarter turns the odometry over-reports by 5 %
        for o, m in [(0.0, 0.0)] * 2 + [(0.105, 0.1)] * 15 + [(0.0, 0.0)] * 3:
            cal.update(np.array([0.0, 0.0, o]), np.array([0.0, 0.0, m]), both)
    assert cal.factors[0] == pytest.approx(0.025 / 0.024, abs=0.003) and cal.factors[2] == 1.0
    for _ in range(400):  # 10 m of odometry 20 % short: the correction stops at 10 %
        cal.update(np.array([0.02, 0.0, 0.0]), np.array([0.025, 0.0, 0.0]), both)
    assert cal.factors[0] == pytest.approx(1.1)


def test_a_wide_cluster_on_two_submaps_sharing_scans_does_not_bend_ring_004(tmp_path):
    """carmen-ring-004-x1 (a 78 x 41 m ring, odometry 4 % short, 1.6 % under-turning): ten wide matches on
    submaps 0 and 1, which hold the same scans, once voted a 9.5 m false correction along the west corridor
    (relations 3.17 m, 25 % ghost walls); counted as one piece of evidence they wait, and the lap closes."""
    made = cs.make_log(4, tmp_path)
    assert made["name"] == "carmen-ring-004-x1"
    row = cs.run_slam(made)
    assert row["revisit_trans_mean"] <= 0.1 and row["trans_mean"] <= 0.05
    assert row["ghost_wall_share_aligned"] <= 0.02
