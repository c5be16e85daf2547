"""Tests of the CARMEN log reader: good lines, malformed lines named by number, gz and plain."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

from slam.carmen import CarmenFormatError, CarmenOdom, CarmenScan, iter_log, load_log

FLASER = "FLASER 5 1.0 2.0 81.91 3.5 0.2 1.0 2.0 0.5 1.1 2.1 0.6 100.25 host 0.0"
ODOM = "ODOM 1.0 2.0 0.5 0.1 0.0 0.0 100.20 host 0.0"
ROBOTLASER = ("ROBOTLASER1 0 -1.5707963 3.1415927 0.7853982 8.0 0.01 0 5 1.0 9.0 2.0 3.0 4.0 0 "
              "0.1 0.0 0.0 1.0 2.0 0.3 0.0 0.0 0.5 0.5 0.2 101.5 host 1.0")


DATASETS = Path(__file__).resolve().parents[1] / "data" / "datasets"  # the logs in the repository (data/datasets/README.md)


def write(tmp_path: Path, lines: list[str], name: str = "x.log") -> Path:
    text = "\n".join(lines) + "\n"
    path = tmp_path / name
    if name.endswith(".gz"):
        with gzip.open(path, "wt") as f:
            f.write(text)
    else:
        path.write_text(text)
    return path


def test_flaser_odom_and_robotlaser_lines_parse(tmp_path: Path) -> None:
    path = write(tmp_path, ["# comment", "PARAM robot_x 1", ODOM, FLASER, ROBOTLASER])
    scans, odom = load_log(path)
    assert [type(r) for r in iter_log(path)] == [CarmenOdom, CarmenScan, CarmenScan]
    s = scans[0]
    assert s.stamp == 100.25
    np.testing.assert_allclose(np.degrees(s.angles), [-90, -45, 0, 45, 90])
    np.testing.assert_array_equal(s.ranges, [1.0, 2.0, np.nan, 3.5, 0.2])  # 81.91 = no return
    np.testing.assert_allclose(s.odom_pose, [1.1, 2.1, 0.6])  # the odom_* fields, not the corrected pose
    np.testing.assert_array_equal(s.offsets, np.zeros(5))
    np.testing.assert_array_equal(s.quality, [63, 63, 0, 63, 63])
    assert odom[0].stamp == 100.20 and np.allclose(odom[0].pose, [1.0, 2.0, 0.5])
    r = scans[1]
    np.testing.assert_allclose(np.degrees(r.angles), [-90, -45, 0, 45, 90], atol=1e-5)
    np.testing.assert_array_equal(r.ranges, [1.0, np.nan, 2.0, 3.0, 4.0])  # 9.0 > max range 8 m
    np.testing.assert_allclose(r.odom_pose, [1.0, 2.0, 0.3])
    assert r.stamp == 101.5


def test_gzip_and_plain_logs_read_the_same(tmp_path: Path) -> None:
    plain, packed = load_log(write(tmp_path, [ODOM, FLASER])), load_log(write(tmp_path, [ODOM, FLASER], "x.log.gz"))
    np.testing.assert_array_equal(plain[0][0].ranges, packed[0][0].ranges)
    assert plain[0][0].stamp == packed[0][0].stamp


@pytest.mark.parametrize("bad, message", [
    ("FLASER 5 1.0 2.0 81.91 3.5", "needs 16 fields, got 6"),  # truncated line
    ("FLASER 6 1.0 2.0 81.91 3.5 0.2 1.0 2.0 0.5 1.1 2.1 0.6 100.25 host 0.0", "needs 17 fields, got 16"),  # wrong count
    ("FLASER 5 1.0 2.0 abc 3.5 0.2 1.0 2.0 0.5 1.1 2.1 0.6 100.25 host 0.0", "non-numeric field 'abc'"),
    ("FLASER five 1.0", "beam count must be an integer"),
    ("ODOM 1.0 2.0 0.5 0.1 0.0", "ODOM needs 10 fields, got 6"),
    ("ROBOTLASER1 0 -1.57 3.14 0.78 8.0 0.01 0 5 1.0 2.0", "ROBOTLASER1 with 5 ranges"),
])
def test_a_malformed_line_is_named_by_file_and_line_number(tmp_path: Path, bad: str, message: str) -> None:
    path = write(tmp_path, ["# header", ODOM, FLASER, bad, FLASER])
    with pytest.raises(CarmenFormatError, match=message) as info:
        load_log(path)
    assert f"{path}:4:" in str(info.value)


def test_a_log_cut_off_mid_line_names_the_last_line(tmp_path: Path) -> None:
    path = tmp_path / "cut.log"
    path.write_text(f"{FLASER}\n{FLASER}\n{FLASER[:40]}")
    with pytest.raises(CarmenFormatError, match=r"cut.log:3: FLASER with 5 ranges needs 16 fields, got \d+"):
        load_log(path)


def test_a_truncated_gzip_file_is_a_clear_error(tmp_path: Path) -> None:
    full = write(tmp_path, [FLASER] * 2000, "big.log.gz").read_bytes()
    cut = tmp_path / "cut.log.gz"
    cut.write_bytes(full[: len(full) // 2])
    with pytest.raises(CarmenFormatError, match="truncated or corrupt compressed file"):
        load_log(cut)


def test_an_empty_file_and_a_missing_file_are_clear_errors(tmp_path: Path) -> None:
    empty = tmp_path / "empty.log"
    empty.write_text("")
    with pytest.raises(CarmenFormatError, match="empty.log: no FLASER, ROBOTLASER1 or ODOM lines"):
        load_log(empty)
    with pytest.raises(CarmenFormatError, match="no laser scans"):
        load_log(write(tmp_path, [ODOM]))
    with pytest.raises(CarmenFormatError, match="not found"):
        load_log(tmp_path / "nope.log")


def test_mit_csail_log_has_1988_scans_of_361_beams_with_no_returns_as_nan() -> None:
    scans, odom = load_log(DATASETS / "mit-csail.clf.gz")
    assert len(scans) == 1988 and not odom
    assert all(len(s.ranges) == 361 for s in scans)
    ranges = np.concatenate([s.ranges for s in scans])
    assert np.isnan(ranges).any() and np.nanmax(ranges) < 80.0
    assert scans[0].stamp == pytest.approx(1134864629.895182)


def test_robotlaser_lines_give_the_laser_pose_in_the_robot_frame_and_the_max_range(tmp_path: Path) -> None:
    first = next(r for r in iter_log(DATASETS / "fr-clinic.log.gz") if isinstance(r, CarmenScan))
    np.testing.assert_allclose(first.sensor_pose, [0.22, 0.0, 0.0], atol=1e-6)  # the hospital laser is 0.22 m ahead
    assert abs(first.max_range_m - 81.9) < 1e-3 and len(first.ranges) in (180, 181)
    assert np.isnan(first.ranges).any() and np.nanmax(first.ranges) < first.max_range_m  # 81.91 = no return
    # robot pose (1, 2, 0.3) with the laser 0.5 m ahead of it along its heading
    laser = (1.0 + 0.5 * np.cos(0.3), 2.0 + 0.5 * np.sin(0.3), 0.3)
    line = ("ROBOTLASER1 0 -1.5707963 3.1415927 0.7853982 8.0 0.01 0 5 1.0 9.0 2.0 3.0 4.0 0 "
            f"{laser[0]} {laser[1]} {laser[2]} 1.0 2.0 0.3 0.0 0.0 0.5 0.5 0.2 101.5 host 1.0")
    scans, _ = load_log(write(tmp_path, [line]))
    np.testing.assert_allclose(scans[0].sensor_pose, [0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(scans[0].odom_pose, [1.0, 2.0, 0.3])
    np.testing.assert_array_equal(scans[0].ranges, [1.0, np.nan, 2.0, 3.0, 4.0])  # 9.0 >= max_range 8.0
    wide = line.replace("0.7853982 8.0", "0.9 8.0")  # 5 beams 0.9 rad apart do not fit in a pi field of view
    with pytest.raises(CarmenFormatError, match="fov"):
        load_log(write(tmp_path, [wide], "wide.log"))
