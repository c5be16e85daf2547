"""When the residual is damage, a slip or a collision: thresholds from the twin's own noise, and the rule.

Thresholds (``Thresholds``' defaults) are set from the residual's distribution in NOMINAL walking,
measured by scripts/bench_twin.py --noise (see docs/design.md, "The shadow twin", for the numbers):
the largest nominal window residual times a safety margin. A residual must stay over a threshold
for ``sustain_s`` before it is an alarm, so one bad SLAM match is not one.

The rule, in this order:
- **collision**: the residual is over a threshold (or the robot fell short by half the shortfall
  threshold) and the latest scan shows something within ``front_m`` beyond the footprint in the
  predicted direction of travel: what it walked into turns it as much as it stops it;
- **damage**: the heading or the lateral residual is over its threshold (a limp, stuck or missing
  leg turns the robot or pushes it sideways while it walks);
- **slip**: only the along-track shortfall is over its threshold, with nothing in front (the feet
  slide: a slippery floor).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Thresholds:
    """Alarm thresholds over one residual window; units in the names."""

    window_s: float = 5.0  # rolling window the motions are compared over [s]
    heading_rad: float = 0.03  # |heading drift| over a full window (1.7 deg; nominal max 0.021)
    lateral_m: float = 0.06  # sideways drift over a full window (nominal max 0.040, strafing)
    shortfall_m: float = 0.05  # the robot went this much less far than predicted (nominal max 0.025)
    sustain_s: float = 0.3  # the condition holds this long before it is an alarm
    clear_s: float = 3.0  # quiet this long before a new alarm of the same kind
    min_motion_m: float = 0.03  # the prediction moved at least this far (or turned min_turn_rad) in the window
    min_turn_rad: float = 0.05
    front_m: float = 0.2  # beyond the footprint: an obstacle this close ahead makes a shortfall a collision

    def to_dict(self) -> dict:
        return {k: float(v) for k, v in asdict(self).items()}


def moving(res: dict, th: Thresholds) -> bool:
    """The prediction walked or turned in the window (an idle robot has no residual to speak of)."""
    return res["pred_m"] >= th.min_motion_m or abs(res.get("pred_turn_rad", 0.0)) >= th.min_turn_rad


def front_range_m(angles: np.ndarray, ranges: np.ndarray, heading_rad: float, half_width_rad: float = np.deg2rad(45)) -> float:
    """Nearest return [m] within +-half_width of ``heading_rad`` (body frame); inf when none."""
    a = np.asarray(angles, dtype=float)
    r = np.asarray(ranges, dtype=float)
    d = np.abs((a - heading_rad + np.pi) % (2 * np.pi) - np.pi)
    sel = (d <= half_width_rad) & np.isfinite(r)
    return float(np.min(r[sel])) if np.any(sel) else float("inf")


def classify(res: dict, th: Thresholds, front_m: float, footprint_m: float) -> tuple[str, str] | None:
    """(kind, detail) when this window's residual is over a threshold, else None. ``front_m``: nearest return ahead [m]."""
    heading, lateral, along = res["heading_rad"], res["lateral_m"], res["along_m"]
    blocked = front_m <= footprint_m + th.front_m
    turned = abs(heading) >= th.heading_rad or lateral >= th.lateral_m
    if blocked and (turned or along <= -th.shortfall_m * 0.5):
        return "collision", (f"walked {max(-along, 0.0):.2f} m less than predicted and turned {np.rad2deg(abs(heading)):.1f} deg "
                             f"in {res['span_s']:.1f} s; obstacle {front_m:.2f} m ahead")
    if turned:
        side = "left" if heading > 0 else "right"
        return "damage", (f"unexplained turn {np.rad2deg(abs(heading)):.1f} deg to the {side} and {lateral:.2f} m sideways "
                          f"in {res['span_s']:.1f} s ({res['pred_m']:.2f} m walked)")
    if along <= -th.shortfall_m:
        return "slip", f"walked {-along:.2f} m less than predicted in {res['span_s']:.1f} s, nothing ahead"
    return None
