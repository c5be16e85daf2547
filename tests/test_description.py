"""Robot description: loading, validation, calibration write-back (spider/robot/description.py)."""

import shutil

import numpy as np
import pytest
import yaml

from gait.kinematics import foot_positions
from spider.robot.description import load_description, neutral_joints, write_calibration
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


@pytest.mark.parametrize("change, why", [
    ({"step_hight_m": 0.03}, r"unknown gait setting\(s\) step_hight_m; valid: .*step_height_m"),
    ({"step_height_m": "high"}, r"'step_height_m' must be a number, got 'high'"),
    ({"max_speed_mps": -0.3}, r"'max_speed_mps' must be a finite number > 0, got -0.3"),
    ({"max_speed_mps": True}, r"'max_speed_mps' must be a number, got True"),
    ({"duty_factor": 1.2}, r"'duty_factor' must be in \(0, 1\), got 1.2"),
    ({"pattern": "trot"}, r"'pattern': unknown gait pattern 'trot'; choose one of: tetrapod, ripple, wave"),
    ({"patterns": {"ripple": {"cycle_time_s": 0}}}, r"'patterns.ripple.cycle_time_s' must be a finite number > 0"),
    ({"patterns": {"ripple": {"cycle_s": 1.0}}}, r"'patterns.ripple' must be a mapping with cycle_time_s"),
    ({"patterns": ["ripple"]}, r"'patterns' must map pattern names"),
])
def test_a_bad_gait_section_is_a_config_error_naming_the_file_and_key_at_load(tmp_path, change, why):
    raw = yaml.safe_load(DEFAULT_DESCRIPTION.read_text())
    raw["gait"].update(change)
    p = tmp_path / "spider.yaml"
    p.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match=f"robot description {p}: gait: .*{why}"):
        load_description(p)


def test_the_default_gait_section_loads_into_the_gait_parameters():
    p = DESC.gait_params()
    assert p.pattern == DESC.gait_defaults["pattern"] and p.step_height_m == DESC.gait_defaults["step_height_m"]
    assert p.body_height_m == DESC.stance_body_height_m
