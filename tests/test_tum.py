"""Tests of the TUM trajectory writer and reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slam.tum import TumFormatError, read_tum, write_tum


def test_se2_poses_round_trip_through_a_tum_file(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    stamps = 1e9 + np.cumsum(rng.uniform(0.05, 0.2, 50))
    poses = np.column_stack([rng.normal(0, 10, 50), rng.normal(0, 10, 50), rng.uniform(-np.pi, np.pi, 50)])
    write_tum(tmp_path / "t.tum", stamps, poses)
    t, p = read_tum(tmp_path / "t.tum")
    np.testing.assert_allclose(t, stamps, atol=1e-6)
    np.testing.assert_allclose(p[:, :2], poses[:, :2], atol=1e-6)
    np.testing.assert_allclose(np.angle(np.exp(1j * (p[:, 2] - poses[:, 2]))), 0.0, atol=1e-8)


def test_the_file_holds_z_zero_and_a_yaw_quaternion(tmp_path: Path) -> None:
    write_tum(tmp_path / "t.tum", np.array([1.5]), np.array([[1.0, 2.0, np.pi / 2]]))
    row = [float(v) for v in (tmp_path / "t.tum").read_text().splitlines()[1].split()]
    np.testing.assert_allclose(row, [1.5, 1.0, 2.0, 0, 0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-9)


def test_a_3d_quaternion_reads_back_its_yaw(tmp_path: Path) -> None:
    yaw = 0.7  # rotation about z by yaw then a small roll: the yaw survives
    q_yaw = np.array([0, 0, np.sin(yaw / 2), np.cos(yaw / 2)])
    (tmp_path / "t.tum").write_text(f"0 1 2 3 {q_yaw[0]} {q_yaw[1]} {q_yaw[2]} {q_yaw[3]}\n")
    assert read_tum(tmp_path / "t.tum")[1][0, 2] == pytest.approx(yaw)


@pytest.mark.parametrize("line, message", [
    ("1 2 3 0 0 0 1", "expected 8 fields"),
    ("1 2 x 0 0 0 0 1", "non-numeric"),
    ("1 2 3 0 0 0 0 0", "not unit length"),
    ("1 2 nan 0 0 0 0 1", "non-finite"),
])
def test_a_malformed_line_is_named(tmp_path: Path, line: str, message: str) -> None:
    path = tmp_path / "bad.tum"
    path.write_text(f"# t x y z qx qy qz qw\n0 0 0 0 0 0 0 1\n{line}\n")
    with pytest.raises(TumFormatError, match=f"bad.tum:3: .*{message}"):
        read_tum(path)


def test_an_empty_file_is_a_clear_error(tmp_path: Path) -> None:
    (tmp_path / "e.tum").write_text("# nothing\n")
    with pytest.raises(TumFormatError, match="empty trajectory"):
        read_tum(tmp_path / "e.tum")
