"""Where to enter a pattern's cycle when walking starts or the pattern changes.

With every foot down (at the start, or at a touch-down moment while walking), the engine picks
the cycle phase at which the feet are closest to where the pattern expects them in steady state
for the target twist (stance: on the stroke; swing: on the swing curve). Legs just put down may
not lift at once, and a swing may not start with less than half its nominal time left.
"""

from __future__ import annotations

import numpy as np

from gait.foot_trajectory import foot_velocity, hermite5, touchdown_targets
from gait.phase import Pattern, leg_phases

MIN_START_SWING = 0.5  # a swing entered mid-way keeps at least this fraction of its nominal time


def expected_feet(phases: np.ndarray, neutral_xy: np.ndarray, twist: np.ndarray, duty: float, cycle_time_s: float,
                  end_velocity_frac: float) -> np.ndarray:
    """Steady-state foot positions (..., 8, 2) [m] at per-leg phases (..., 8) for a constant twist."""
    T, d = cycle_time_s, duty
    touch = touchdown_targets(neutral_xy, twist, d * T)  # (8, 2)
    vel = foot_velocity(neutral_xy, twist)
    stance = touch + vel * (phases * T)[..., None]
    s = np.clip((phases - d) / (1 - d), 0.0, 1.0)
    v = end_velocity_frac * vel
    swing = hermite5(touch + vel * d * T, v, touch, v, (1 - d) * T, s)
    return np.where((phases >= d)[..., None], swing, stance)


def entry_phase(pattern: Pattern, duty: float, cycle_time_s: float, feet_xy: np.ndarray, neutral_xy: np.ndarray,
                twist: np.ndarray, end_velocity_frac: float, just_down: np.ndarray, legs: np.ndarray | None = None) -> float:
    """Cycle phase in [0, 1) at which to (re)enter ``pattern`` with the feet at ``feet_xy`` (8, 2).

    ``legs`` (8,) bool: the legs that walk (None: all); lost legs are left out of the cost.
    """
    vel = foot_velocity(neutral_xy, twist)
    scale = max(float(np.linalg.norm(vel, axis=1).max()) * duty * cycle_time_s, 0.01)  # stride [m]
    candidates = np.unique(np.concatenate([(duty - pattern.offsets) % 1.0, np.linspace(0.0, 1.0, 97)[:-1]]))  # (K,)
    ph = leg_phases(candidates[:, None], pattern.offsets)  # (K, 8)
    swing = ph >= duty
    expect = expected_feet(ph, neutral_xy, twist, duty, cycle_time_s, end_velocity_frac)  # (K, 8, 2)
    legs = np.ones(8, dtype=bool) if legs is None else np.asarray(legs, dtype=bool)
    cost = (np.linalg.norm(feet_xy - expect, axis=-1) * legs).sum(axis=1) / scale
    too_late = (1.0 - ph) < MIN_START_SWING * (1.0 - duty) - 1e-9
    swing = swing & legs
    cost += 100.0 * np.sum(swing & (just_down | too_late), axis=1) + 1e-3 * np.sum(swing, axis=1)
    # Symmetric patterns tie at the start (tetrapod: phi and phi + 0.5 mirror each other; wave: four phases):
    # argmin takes the first minimum of the ascending candidates, so round-off decides among equal costs
    # (deterministic for given inputs; a tolerance-based tie-break would change the wave's and the
    # strafing tetrapod's entry phase).
    return float(candidates[int(np.argmin(cost))])
