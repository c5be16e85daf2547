"""When the residual is damage, a slip or a collision: thresholds from the twin's own noise, and the rule.

Thresholds (``Thresholds``' defaults) are set from the residual's distribution in NOMINAL walking,
measured by scripts/bench_twin.py --series (docs/design.md, "The shadow twin", has the numbers).
The estimator's error over a window grows with how much the motion changes in it, so each window
gets its own thresholds (``window_thresholds``). A steady value (constant speed and turn rate)
rises with the window's summed change of predicted twist, up to the unconditioned cap. Measured
nominal maxima: heading 0.008 rad steady against 0.022 rad with turn-in-place reversals. The
shortfall is 0.004 m steady against 0.014 m at starts and reversals, but one SLAM jump of 2.4 cm
in a steady walk sets its steady threshold. Each residual is normalised by its threshold. The
window is over when one of them is >= 1 OR their sum is >= ``combined`` (2.0; nominal sum at most
1.7). A residual must stay over for ``sustain_s`` before it is an alarm, so one
bad SLAM match is not one. An alarm stays one alarm while the residual stays over (a slip growing
into what the rule calls damage is the same episode); only a collision, something new in the way,
opens another.

The rule, in this order:
- **collision**: over, and the latest scan shows something within ``front_m`` beyond the footprint
  in the predicted direction of travel (what it walked into turns it as much as it stops it); while
  a collision alarm is in force, anything that close in ANY direction keeps it a collision (the
  robot pushing along a wall or a box turns and slides: that is still the collision, not damage);
- **slip**: the along-track shortfall dominates, the heading and sideways drift are each under half
  their threshold, and the shortfall is at most ``slip_max_fraction`` of the predicted travel, over
  the window and over its last ``recent_s`` (the feet slide on every leg alike: the robot goes a
  little less far and does not turn; a lost rear leg or a dragging body falls short by far more,
  measured 9-20 % over the last 1.5 s within a second of its shortfall being over, more by the alarm,
  against 2 % for sliding friction 0.15). Walking a curve on a slippery floor
  the robot also turns a little less than predicted, which the body's motion cannot tell from a
  weak leg on the outer side (tried: calling a small under-turn a slip made five right-side limps
  on a left-turning route slips); that case is damage here. Nor can it tell a slippery floor
  from a limp rear femur walking straight (both about 2 % short, no turn): that is a slip here.
  The diagnosis, which replays both, names them, with no better separation (tried: letting it
  settle the kind turned one-side limps into "right feet slip" and the floor into a leg fault);
- **damage**: everything else over threshold (a limp, stuck or missing leg turns the robot or pushes
  it sideways while it walks, or makes it drag).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Thresholds:
    """Alarm thresholds over one residual window; units in the names (docs/design.md has how they were measured)."""

    window_s: float = 5.0  # rolling window the motions are compared over [s]
    turn_gain: float = 1.0  # the predicted turn is scaled by this before comparing (a model that turns more than the robot)
    heading_rad: float = 0.025  # |heading drift| over a full window, at most (an unsteady window: turns reversed, started, stopped)
    lateral_m: float = 0.05  # sideways drift over a full window (nominal max 0.040, strafing)
    shortfall_m: float = 0.025  # the robot went this much less far than predicted, at most (starts, stops, reversals)
    steady_heading_rad: float = 0.012  # ... in a window whose turn rate does not change (nominal max 0.008)
    heading_per_turn_change: float = 0.05  # [rad per rad/s]: added per summed turn-rate change in the window
    steady_shortfall_m: float = 0.021  # ... in a window whose speed does not change (nominal max 0.019: a SLAM jump)
    shortfall_per_speed_change: float = 0.04  # [m per m/s]: added per summed speed change in the window
    steady_min_m: float = 0.25  # the steady values apply once the prediction walked this far in the window [m]
    combined: float = 2.0  # sum of the three residuals, each over its threshold (nominal max 1.7)
    slip_max_fraction: float = 0.1  # a slip falls short by at most this fraction of the predicted travel
    recent_s: float = 1.5  # the span the recent shortfall rate is fitted over [s]
    sustain_s: float = 0.3  # the condition holds this long before it is an alarm
    clear_s: float = 3.0  # quiet this long before a new alarm of the same kind
    min_motion_m: float = 0.03  # the prediction moved at least this far (or turned min_turn_rad) in the window
    min_turn_rad: float = 0.05
    front_m: float = 0.2  # beyond the footprint: an obstacle this close ahead makes a shortfall a collision

    def to_dict(self) -> dict:
        return {k: float(v) for k, v in asdict(self).items()}


def window_thresholds(res: dict, th: Thresholds) -> tuple[float, float, float]:
    """(heading [rad], lateral [m], shortfall [m]) thresholds for this window.

    The estimator's error over a window grows with how much the motion changes in it (measured:
    the nominal heading residual's maximum rises from 0.008 rad in windows of constant turn rate to
    0.022 rad with turn-in-place reversals; the shortfall's from 0.004 m at constant speed to 0.014 m
    at starts and reversals). So each threshold is its steady value plus a slope times the window's
    summed change of predicted twist (``pred_dw``, ``pred_dv``: spider/twin/residual.py's
    ``twist_changes``), capped at the unconditioned threshold. A window without them gets the caps."""
    if res.get("pred_m", 0.0) < th.steady_min_m:  # slow or turning in place: the caps (SLAM's error is not in proportion)
        return th.heading_rad, th.lateral_m, th.shortfall_m
    dw, dv = float(res.get("pred_dw", float("inf"))), float(res.get("pred_dv", float("inf")))
    heading = min(th.heading_rad, th.steady_heading_rad + th.heading_per_turn_change * dw)
    shortfall = min(th.shortfall_m, th.steady_shortfall_m + th.shortfall_per_speed_change * dv)
    return heading, th.lateral_m, shortfall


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


def scores(res: dict, th: Thresholds) -> tuple[float, float, float]:
    """(heading, lateral, shortfall) residuals of a window, each over its threshold for the window (1 = at it)."""
    h, lat, short = window_thresholds(res, th)
    return abs(res["heading_rad"]) / h, res["lateral_m"] / lat, max(-res["along_m"], 0.0) / short


def over(res: dict, th: Thresholds) -> bool:
    """One normalised residual at its threshold, or their sum at ``combined``."""
    z = scores(res, th)
    return max(z) >= 1.0 or sum(z) >= th.combined


def classify(res: dict, th: Thresholds, front_m: float, footprint_m: float, near_m: float = float("inf"),
             colliding: bool = False, recent: dict | None = None) -> tuple[str, str] | None:
    """(kind, detail) when this window's residual is over, else None.

    ``front_m``: nearest return ahead [m]; ``near_m``: nearest return in any direction [m];
    ``colliding``: a collision alarm is in force; ``recent``: the residual of the last ``recent_s``
    (the shortfall RATE now: a fault switched on a second ago shows a small fraction of the whole
    window's travel, so a slip is also told by the recent fraction).
    """
    if not over(res, th):
        return None
    heading, lateral, along = res["heading_rad"], res["lateral_m"], res["along_m"]
    zh, zl, zs = scores(res, th)
    reach = footprint_m + th.front_m
    if front_m <= reach or (colliding and near_m <= reach):
        where = f"obstacle {front_m:.2f} m ahead" if front_m <= reach else f"obstacle {near_m:.2f} m away"
        return "collision", (f"walked {max(-along, 0.0):.2f} m less than predicted and turned {np.rad2deg(abs(heading)):.1f} deg "
                             f"in {res['span_s']:.1f} s; {where}")
    fraction = -along / max(res["pred_m"], 1e-6)
    if recent is not None and recent["pred_m"] >= th.min_motion_m * 0.5:
        fraction = max(fraction, -recent["along_m"] / recent["pred_m"])
    if zs >= max(zh, zl) and zh < 0.5 and zl < 0.5 and fraction <= th.slip_max_fraction:
        return "slip", (f"walked {-along:.2f} m less than predicted ({-along / max(res['pred_m'], 1e-6):.0%} of "
                        f"{res['pred_m']:.2f} m) in {res['span_s']:.1f} s and turned {np.rad2deg(abs(heading)):.1f} deg, nothing ahead")
    side = "left" if heading > 0 else "right"
    return "damage", (f"unexplained turn {np.rad2deg(abs(heading)):.1f} deg to the {side}, {lateral:.2f} m sideways and "
                      f"{max(-along, 0.0):.2f} m short in {res['span_s']:.1f} s ({res['pred_m']:.2f} m walked)")
