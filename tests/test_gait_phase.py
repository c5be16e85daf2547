"""Gait pattern table: groups, one-leg-at-a-time wave, ripple pairs, support counts."""

from __future__ import annotations

import numpy as np
import pytest

from gait.phase import PATTERNS, in_stance, leg_phases, pattern

PHIS = np.linspace(0.0, 1.0, 401)[:-1]


def _swinging(name: str, phi: float) -> set[int]:
    p = PATTERNS[name]
    return set(np.flatnonzero(~in_stance(leg_phases(phi, p.offsets), p.duty_factor)).tolist())


def test_tetrapod_alternates_l1_l3_r2_r4_with_l2_l4_r1_r3() -> None:
    groups = {frozenset(_swinging("tetrapod", phi)) for phi in PHIS}
    assert groups == {frozenset({0, 2, 5, 7}), frozenset({1, 3, 4, 6})}


def test_wave_swings_one_leg_at_a_time_and_every_leg_once_per_cycle() -> None:
    order = []
    for phi in PHIS:
        s = _swinging("wave", phi)
        assert len(s) == 1
        if not order or order[-1] != next(iter(s)):
            order.append(next(iter(s)))
    assert sorted(order) == list(range(8)) and len(order) == 8


def test_ripple_swings_overlapping_left_right_pairs() -> None:
    pairs = {frozenset(_swinging("ripple", phi)) for phi in PHIS}
    assert len(pairs) == 4
    for pair in pairs:
        assert len(pair) == 2 and len({leg // 4 for leg in pair}) == 2  # one left, one right


@pytest.mark.parametrize("name, min_support", [("tetrapod", 4), ("ripple", 6), ("wave", 7)])
def test_support_count_never_drops_below_the_pattern_minimum(name: str, min_support: int) -> None:
    assert min(8 - len(_swinging(name, phi)) for phi in PHIS) == min_support


def test_duty_factors_match_the_pattern_support() -> None:
    assert [PATTERNS[n].duty_factor for n in ("tetrapod", "ripple", "wave")] == [0.5, 0.75, 0.875]


def test_unknown_pattern_names_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="tetrapod, ripple, wave"):
        pattern("gallop")
