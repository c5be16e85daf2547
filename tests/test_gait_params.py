"""GaitParams from the description's gait: section; transitions into a pattern's cycle."""

from __future__ import annotations

import numpy as np
import pytest

from gait.kinematics import neutral_feet
from gait.params import gait_params_from
from gait.phase import PATTERNS, leg_phases
from gait.transitions import entry_phase
from spider.robot.description import load_description

DESC = load_description()


def test_description_gait_section_sets_the_defaults() -> None:
    p = gait_params_from(DESC.gait_defaults, DESC.stance_foot_radius_m, DESC.stance_body_height_m, DESC.foot_radius_m)
    g = DESC.gait_defaults
    assert p.pattern == g["pattern"] and p.step_height_m == g["step_height_m"]
    assert p.cycle(g["pattern"]) == (g["cycle_time_s"], g["duty_factor"])
    assert p.cycle("wave") == (g["patterns"]["wave"]["cycle_time_s"], g["patterns"]["wave"]["duty_factor"])
    assert p.body_height_m == DESC.stance_body_height_m and p.foot_ball_m == DESC.foot_radius_m


def test_unknown_settings_and_bad_timing_name_the_valid_choices() -> None:
    with pytest.raises(ValueError, match="valid: .*step_height_m"):
        gait_params_from({"step_hight_m": 0.03}, 0.15, 0.11, 0.012)
    with pytest.raises(ValueError, match="duty_factor"):
        gait_params_from({"duty_factor": 1.2}, 0.15, 0.11, 0.012)
    with pytest.raises(ValueError, match="tetrapod, ripple, wave"):
        gait_params_from({"patterns": {"trot": {"cycle_time_s": 1.0}}}, 0.15, 0.11, 0.012)


def test_tetrapod_starts_with_stance_legs_mid_stroke_and_swing_legs_mid_swing() -> None:
    geom = DESC.geometry()
    xy = neutral_feet(geom, 0.15, 0.11, 0.012)[:, :2]
    pat = PATTERNS["tetrapod"]
    phi = entry_phase(pat, 0.5, 0.8, xy, xy, np.array([0.1, 0.0, 0.0]), 1.0, np.zeros(8, dtype=bool))
    ph = np.sort(np.unique(np.round(leg_phases(phi, pat.offsets), 9)))
    assert np.allclose(ph, [0.25, 0.75])
