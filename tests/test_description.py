"""Robot description: loading, validation, calibration write-back (spider/description.py)."""

import shutil

import numpy as np
import pytest

from gait.kinematics import foot_positions
from spider.description import load_description, neutral_joints, write_calibration
from spider.errors import ConfigError
from spider.paths import DEFAULT_DESCRIPTION

DESC = load_description()


def test_the_default_description_maps_24_joints_to_distinct_channels_on_two_boards():
    assert [b.address for b in DESC.boards] == [0x40, 0x41]
    pairs = set(zip(DESC.board_index.ravel(), DESC.channel.ravel()))
    assert len(pairs) == 24


def test_neutral_stance_puts_every_foot_on_the_ground_plane():
    feet = foot_positions(DESC.geometry(), neutral_joints(DESC))
    np.testing.assert_allclose(feet[:, 2], -DESC.stance_body_height_m + DESC.foot_radius_m, atol=1e-9)


def test_missing_file_and_malformed_yaml_give_clear_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_description(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("legs: [\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_description(bad)


def test_a_duplicated_channel_is_rejected(tmp_path):
    p = tmp_path / "spider.yaml"
    p.write_text(DEFAULT_DESCRIPTION.read_text().replace("channels: [3, 4, 5]", "channels: [0, 4, 5]", 1))
    with pytest.raises(ConfigError, match="share one board channel"):
        load_description(p)


def test_calibration_trims_are_written_back_and_reload(tmp_path):
    p = tmp_path / "spider.yaml"
    shutil.copy(DEFAULT_DESCRIPTION, p)
    trim = np.arange(24, dtype=float).reshape(8, 3) / 4
    write_calibration(p, trim)
    np.testing.assert_allclose(load_description(p).trim_deg, trim)
    assert "servo_map:" in p.read_text()  # the rest of the file is kept
