"""Gait pattern table for eight legs: per-leg phase offsets and duty factor, and phase bookkeeping.

Phase convention: leg i is at phase p_i = (phi + offset_i) mod 1 of the cycle; it is in stance for
p_i < duty and in swing for duty <= p_i < 1 (lift-off at p = duty, touch-down at p = 1 = 0).
Legs 0..7 = L1 L2 L3 L4 R1 R2 R3 R4.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Pattern(NamedTuple):
    """A periodic gait: which legs swing when."""

    name: str
    offsets: np.ndarray  # (8,) phase offsets in [0, 1)
    duty_factor: float  # fraction of the cycle a leg is in stance
    cycle_time_s: float  # default cycle time [s]


def _swing_order(order: list[int], slots: int) -> np.ndarray:
    """Offsets such that the legs in ``order`` start their swings one slot (1/slots cycle) apart."""
    offsets = np.zeros(8)
    for k, leg in enumerate(order):
        offsets[leg] = ((1.0 - 1.0 / slots) - k / slots) % 1.0  # slot k: swing at phi in [k/s, (k+1)/s)
    return offsets


# Tetrapod: two groups of four alternate, L1 L3 R2 R4 vs L2 L4 R1 R3.
_TETRAPOD = np.array([0.0, 0.5, 0.0, 0.5, 0.5, 0.0, 0.5, 0.0])
# Ripple: each side a back-to-front wave, the sides half a cycle apart: overlapping diagonal pairs
# (L4 R2), (L3 R1), (L2 R4), (L1 R3) swing together.
_RIPPLE = np.array([0.0] * 8)
for _k, (_l, _r) in enumerate([(3, 5), (2, 4), (1, 7), (0, 6)]):
    _RIPPLE[[_l, _r]] = (0.75 - _k * 0.25) % 1.0
# Wave: one leg at a time, back to front on the left, then on the right.
_WAVE = _swing_order([3, 2, 1, 0, 7, 6, 5, 4], 8)

PATTERNS: dict[str, Pattern] = {
    "tetrapod": Pattern("tetrapod", _TETRAPOD, 0.5, 0.8),
    "ripple": Pattern("ripple", _RIPPLE, 0.75, 1.2),
    "wave": Pattern("wave", _WAVE, 0.875, 2.4),
}


CUSTOM = "custom"  # the pattern whose per-leg offsets and duties come from the gait settings (gait.params.CustomGait)


def custom_pattern(offsets, duty_factor: float, cycle_time_s: float) -> Pattern:
    """The "custom" pattern for per-leg ``offsets`` (8,); ``duty_factor`` is the legs' mean (each leg has its own)."""
    return Pattern(CUSTOM, np.asarray(offsets, dtype=float) % 1.0, float(duty_factor), float(cycle_time_s))


def pattern(name: str) -> Pattern:
    """The named pattern or ValueError naming the valid ones."""
    if name not in PATTERNS:
        raise ValueError(f"unknown gait pattern '{name}'; choose one of: {', '.join(PATTERNS)}")
    return PATTERNS[name]


def leg_phases(phi: float, offsets: np.ndarray) -> np.ndarray:
    """Per-leg phase in [0, 1) at cycle phase ``phi`` -> (8,)."""
    return (phi + offsets) % 1.0


def in_stance(phases: np.ndarray, duty_factor: float) -> np.ndarray:
    """Stance mask (8,) bool for per-leg phases."""
    return phases < duty_factor
