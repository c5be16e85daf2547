"""SLAM internals (issue 10, structure 6): parts talk through public methods, and defaults live in slam/config.py."""

import ast
import inspect
from pathlib import Path

import numpy as np

from slam.config import FrontEndConfig, LoopClosureConfig, SlamConfig
from slam.global_slam import GlobalSlam
from slam.local_slam import LocalSlam
from slam.loop_closure import LoopClosureSearch

SLAM = Path(__file__).resolve().parents[1] / "slam"


def test_no_slam_module_reads_another_objects_private_fields():
    found = []
    for path in sorted(SLAM.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                    and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))):
                found.append(f"{path.name}:{node.lineno} .{node.attr}")
    assert not found, found


def test_the_parts_take_their_config_section_and_nothing_else():
    for cls, params in ((LocalSlam, ["initial_pose", "front_end", "submap"]), (GlobalSlam, ["cfg"]), (LoopClosureSearch, ["cfg"])):
        assert list(inspect.signature(cls).parameters) == params, cls.__name__
    local = LocalSlam(np.zeros(3))
    fe = FrontEndConfig()
    assert (local.translation_weight, local.rotation_weight) == (fe.translation_weight, fe.rotation_weight) == (0.1, 0.1)
    assert local.angular_window_rad == fe.angular_window_rad and local.kf_angle == fe.keyframe_angle_rad
    assert LoopClosureSearch().cache_size == LoopClosureConfig().cache_submaps


def test_every_config_value_is_a_named_field_with_its_unit():
    cfg = SlamConfig().to_dict()
    units = ("_m", "_rad", "_s", "_mps", "_hz", "_mb")
    unitless = {"search_depth", "refine_iterations", "fast_path_ratio", "velocity_window_scans", "window_sigmas",
                "min_window_scale", "max_window_scale", "second_prior_window_fraction", "score_smoothing",
                "scans_per_submap", "hit_probability", "miss_probability", "min_probability", "max_probability",
                "free_probability", "max_logodds", "every_n_nodes", "max_submaps_per_node", "min_score",
                "global_min_score", "robust_kernel", "robust_delta", "cache_submaps", "optimize_every_n_nodes",
                "optimize_iterations", "final_iterations", "refine_translation_weight", "refine_rotation_weight",
                "translation_weight", "rotation_weight", "max_refine_shift", "degenerate_min_points",
                "second_prior_min_gain", "outlier_sigmas", "overlap_search_min_score", "overlap_min_score", "min_overlap",
                "odometry_scale_min_points", "odometry_scale_max_correction", "full_information_points",
                "wide_min_score", "wide_min_cluster", "wide_min_information", "wide_guided_hypotheses",
                "wide_solve_iterations", "place_rings", "place_sectors", "place_prefilter", "place_max_distance",
                "place_min_score", "search_threads", "odometry_scale_heading",
                "wide_disjoint_submaps", "window_from_closures"}
    for section, fields in cfg.items():
        if not isinstance(fields, dict):
            continue
        for name in fields:
            assert name.endswith(units) or "_per_" in name or name in unitless, f"{section}.{name}: unit?"
