"""The gait as a point of [0, 1]^45: what MAP-Elites mutates, decoded into a ``gait:`` mapping of the custom pattern.

Layout of the genome (each entry in [0, 1], mapped linearly onto its range):

    0..7    per-leg phase offset          [0, 1)
    8..15   per-leg duty factor           [0.35, 0.9]
    16..23  per-leg stride scale          [0.6, 1.4]   (1: the leg strokes with the body)
    24..31  per-leg foot radius offset    [-0.02, 0.02] m
    32..39  per-leg foot angle offset     [-12, 12] deg about the coxa axis
    40      cycle time                    [0.5, 2.4] s
    41      step height                   [0.02, 0.06] m
    42      body height                   [0.09, 0.125] m
    43, 44  body shift x, y               [-0.03, 0.03] m

Leg order L1..L4, R1..R4. ``encode_pattern`` puts the intact robot's own patterns (tetrapod,
ripple, wave) into this space, so a repertoire starts from gaits known to walk.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gait.phase import PATTERNS

N_LEGS = 8
SIZE = 45
_RANGES = np.array(
    [(0.0, 1.0)] * 8 + [(0.35, 0.9)] * 8 + [(0.6, 1.4)] * 8 + [(-0.02, 0.02)] * 8 + [(-12.0, 12.0)] * 8
    + [(0.5, 2.4), (0.02, 0.06), (0.09, 0.125), (-0.03, 0.03), (-0.03, 0.03)]
)  # (45, 2) lowest, highest


def decode(genome: np.ndarray) -> dict[str, Any]:
    """Genome (45,) in [0, 1] -> the ``gait:`` settings of the custom pattern (what gait.params.gait_params_from reads)."""
    g = np.clip(np.asarray(genome, dtype=float), 0.0, 1.0)
    if g.shape != (SIZE,):
        raise ValueError(f"a gait genome has {SIZE} entries, got shape {g.shape}")
    v = _RANGES[:, 0] + g * (_RANGES[:, 1] - _RANGES[:, 0])

    def legs(k: int, digits: int) -> list[float]:
        return [round(float(x), digits) for x in v[8 * k: 8 * k + 8]]

    offsets = [round(float(x) % 1.0, 4) for x in v[0:8]]
    return {
        "pattern": "custom",
        "cycle_time_s": round(float(v[40]), 4),
        "step_height_m": round(float(v[41]), 4),
        "custom": {
            "offsets": offsets, "duty": legs(1, 4), "stride_scale": legs(2, 4), "radius_offset_m": legs(3, 5),
            "angle_offset_deg": legs(4, 3), "body_height_m": round(float(v[42]), 4),
            "body_shift_m": [round(float(v[43]), 5), round(float(v[44]), 5)],
        },
    }


def encode(offsets, duty, cycle_time_s: float, step_height_m: float, body_height_m: float,
           stride_scale=None, radius_offset_m=None, angle_offset_deg=None, body_shift_m=(0.0, 0.0)) -> np.ndarray:
    """Gait settings -> genome (45,), clipped into the ranges (the inverse of ``decode`` inside them)."""
    v = np.concatenate([
        np.asarray(offsets, dtype=float) % 1.0, np.broadcast_to(np.asarray(duty, dtype=float), (8,)),
        np.ones(8) if stride_scale is None else np.asarray(stride_scale, dtype=float),
        np.zeros(8) if radius_offset_m is None else np.asarray(radius_offset_m, dtype=float),
        np.zeros(8) if angle_offset_deg is None else np.asarray(angle_offset_deg, dtype=float),
        [cycle_time_s, step_height_m, body_height_m, *body_shift_m],
    ])
    return np.clip((v - _RANGES[:, 0]) / (_RANGES[:, 1] - _RANGES[:, 0]), 0.0, 1.0)


def encode_pattern(name: str, cycle_time_s: float, duty_factor: float, step_height_m: float, body_height_m: float) -> np.ndarray:
    """One of the intact robot's patterns (tetrapod, ripple, wave) with its timing as a genome."""
    return encode(PATTERNS[name].offsets, duty_factor, cycle_time_s, step_height_m, body_height_m)
