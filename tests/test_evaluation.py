"""Tests of the relations metric (Kuemmerle et al. 2009) and the absolute trajectory error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import se2
from slam.evaluation import RelationsFormatError, absolute_trajectory_error, poses_at, read_relations, relations_error


def test_hand_made_relations_give_the_hand_computed_errors(tmp_path: Path) -> None:
    stamps = np.array([10.0, 11.0, 12.0])
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, np.pi / 2], [1.0, 1.0, np.pi / 2]])
    (tmp_path / "r.relations").write_text(
        "10.0 11.0 1.0 0.0 0.0 0.0 0.0 1.5707963268\n"  # exact: error 0
        "11.0 12.0 1.1 0.0 0.0 0.0 0.0 0.0\n"  # truth 1.1 m ahead, estimate 1.0 m: 0.1 m
        "10.0 12.0 1.0 1.0 0.0 0.0 0.0 1.4835298642\n"  # truth yaw 85 deg, estimate 90: 5 deg
    )
    t1, t2, rel = read_relations(tmp_path / "r.relations")
    r = relations_error(stamps, poses, t1, t2, rel)
    assert r["count"] == 3 and r["missing"] == 0 and r["interpolated"] == 0
    assert r["trans_mean"] == pytest.approx(0.1 / 3, abs=1e-9)
    assert r["trans_std"] == pytest.approx(np.std([0.0, 0.1, 0.0]), abs=1e-9)
    assert r["rot_mean_deg"] == pytest.approx(5.0 / 3, abs=1e-6)


def test_stamps_out_of_order_are_looked_up_and_between_stamps_interpolated() -> None:
    stamps = np.array([2.0, 1.0, 3.0])  # Intel-style: not sorted in file order
    poses = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    p, found, interp = poses_at(stamps, poses, np.array([1.0, 2.0, 2.5, 7.0]))
    np.testing.assert_allclose(p[:3], [[0, 0, 0], [1, 0, 0], [1.5, 0, 0]])
    np.testing.assert_array_equal(found, [True, True, True, False])
    np.testing.assert_array_equal(interp, [False, False, True, False])
    assert np.isnan(p[3]).all()


def test_relations_outside_the_trajectory_are_counted_missing() -> None:
    stamps, poses = np.array([0.0, 1.0]), np.zeros((2, 3))
    r = relations_error(stamps, poses, np.array([0.0, 0.0]), np.array([1.0, 5.0]), np.zeros((2, 3)))
    assert r["count"] == 1 and r["missing"] == 1 and r["trans_mean"] == 0.0


def test_malformed_relations_name_the_line(tmp_path: Path) -> None:
    (tmp_path / "bad.relations").write_text("1 2 0 0 0 0 0 0\n1 2 0 0\n")
    with pytest.raises(RelationsFormatError, match="bad.relations:2: expected 8 fields"):
        read_relations(tmp_path / "bad.relations")


def test_ate_matches_a_hand_computed_toy_case() -> None:
    gt_t = np.array([0.0, 1.0, 2.0, 3.0])
    gt = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], dtype=float)
    est = gt + np.array([[0, 0.3, 0], [0, -0.1, 0], [0, 0.1, 0], [0, 0.1, 0]])
    r = absolute_trajectory_error(gt_t + 0.001, est, gt_t, gt)
    assert r["rmse"] == pytest.approx(np.sqrt((0.09 + 0.01 + 0.01 + 0.01) / 4))  # = 0.1732 m
    assert r["count"] == 4 and r["max"] == pytest.approx(0.3)
    # with alignment: a rotated, shifted copy of the truth has zero error
    moved = se2.compose(np.array([5.0, -2.0, 0.7]), gt)
    assert absolute_trajectory_error(gt_t, moved, gt_t, gt)["rmse"] > 1.0
    aligned = absolute_trajectory_error(gt_t, moved, gt_t, gt, align=True)
    assert aligned["rmse"] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(aligned["alignment"], se2.inverse(np.array([5.0, -2.0, 0.7])), atol=1e-9)
