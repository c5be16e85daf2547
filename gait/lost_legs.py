"""The gait for the legs that work: lost legs folded clear, the remaining five to seven re-phased.

A lost leg (broken, limp, or gone) is held folded, ``FOLDED_Q_RAD`` (femur up, tibia tucked: the
foot about 7 cm above the floor at the nominal height), and never put down. The legs that remain
walk a *re-phased periodic pattern*, not a free gait: a periodic pattern has a fixed rhythm, so
its stability can be checked for the whole cycle once, when a leg is lost (a free gait decides
each step online and can only promise the next one), and it is what the engine, the odometry and
the limits already use.

The patterns ("rolling n x w"): the n working legs in a cyclic order, leg ``order[j]`` lifting at
cycle phase j/n and swinging for w/n of the cycle, so exactly w legs swing at any time and one
lifts as another lands (duty (n - w)/n, a wave for w = 1, ripple-like for w = 2, tetrapod-like for
w = n/2). Fewer legs in swing means more support but, at the servos' swing speed, a slower walk
(the swing-speed limit allows vx <= v_swing w/(n - w)), so the rule takes the largest w for
which some order keeps the CoM inside the support polygon with ``min_margin_m`` to spare:

- no two physically adjacent legs (same side, neighbouring mounts) ever swing together;
- for every order, the body shift at each lift/land switch is the best one inside both support
  polygons (gait/body.py, the feet at neutral), and the order's score is the least margin over
  the cycle; the best order wins (exhaustive over the (n-1)! cyclic orders: 720 for seven legs).

- the order's margin must also hold walking straight ahead at its longest stride (the shift
  planned for it, gait/body.py), and the body shifts keep every stance foot within reach.

Each foot swings in ``fault_swing_time_s`` (0.25 s) under a swing-speed limit of
``fault_max_swing_speed_mps`` (0.5 m/s) instead of the intact gait's 0.4 s and 0.26 m/s: with fewer
legs the duty is longer, and at the intact limits six legs with two in swing (duty 2/3) could not
pass 0.13 m/s. The DS3218s' no-load speed (6.5 rad/s, modelled in the twin) allows it; the twin's
walks measure it (89-102 % of the intact speed for every pair lost, scripts/bench_damage.py).
With the description's geometry that gives, for any one leg lost, seven legs with three in swing
(duty 4/7, cycle 0.58 s; planned margin 0.071-0.080 m) and, for two lost, six legs with two in swing
(duty 2/3, cycle 0.75 s; 0.016-0.062 m), or three for L2 + R2 and L3 + R3 (duty 1/2; 0.018, 0.021 m),
all at the full 0.2 m/s command. When no w reaches ``min_margin_m`` (three legs lost on one side
cannot be statically stable: with the side's last leg in the air the CoM is outside every polygon
of the other side's feet, which stay outboard of their mounts) the best-scoring pattern is taken
anyway, the one with more support on a tie, and its margin says how far off it is.

Three legs lost on one side (``one_side``) have no statically stable gait at all: the intact side's
feet stay on their side of the mounts (the coxa limits), so with the lost side's last leg in the air
the CoM is some 6 cm outside every polygon they form. That case walks a *dynamic* wave instead
(``one_side_pattern``): the lost side's last leg swings first and fastest (0.2 s), then the intact
side from rear to front; the intact side's front and rear feet are turned along the body to their
coxa limits (``one_side_neutral``) so the line the robot rocks about while that leg is up is as
close under the CoM as the legs allow, the middle ones placed 3 cm further out, and the body may
shift 10 cm towards the intact side (``one_side_params``). The body-shift plan counts that leg as
support (gait/body.py ``counted_down``) so it keeps the margin over the rest of the cycle. The robot
rolls a few degrees onto the lifted side and the leg lands before it tips: the margin is negative
while that leg swings and while the intact front leg does (the four feet it leaves do not hold the
CoM either), positive otherwise, and the engine reports it so. The twin measures 46-47 % of the
intact speed at 0.2 m/s commanded for L1 + L2 + L3 and for R1 + R2 + R3 lost, no fall, rolling
about 8 deg (scripts/bench_damage.py).

A lost leg that cannot be lifted (``dragging_legs``: its femur limp or stuck, spider.adaptation.specs)
is not folded but trailed: ``drag_q`` turns its coxa to point behind the walking direction.
"""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple

import numpy as np

from gait.body import REACH_PENALTY_M, best_shifts, shift_grid, shift_schedule
from gait.kinematics import LegGeometry, Reach, out_of_reach
from gait.limits import limit_twist
from gait.params import GaitParams
from gait.phase import Pattern
from gait.stability import margin_grid, support_polygon

FOLDED_Q_RAD = np.radians([0.0, 80.0, -140.0])  # (coxa, femur, tibia): knee high, foot tucked under it
ADJACENT = frozenset({(0, 1), (1, 2), (2, 3), (4, 5), (5, 6), (6, 7)})  # neighbouring mounts on one side
MIN_LEGS = 5  # fewer working legs than this: no statically stable pattern is attempted


class FaultPattern(NamedTuple):
    """A re-phased pattern for the working legs and what the rule found for it."""

    pattern: Pattern  # offsets (8,) (lost legs: 0, unused), duty, cycle time
    order: tuple[int, ...]  # the working legs in lift-off order
    n_swing: int  # w: legs in swing at any time
    margin_m: float  # least stability margin over the cycle at neutral feet, with the best body shift [m]


def folded_q(geom: LegGeometry) -> np.ndarray:
    """The folded pose (3,) [rad] of a lost leg within the joint limits."""
    return np.clip(FOLDED_Q_RAD, geom.lower, geom.upper)


def working_legs(lost) -> np.ndarray:
    """(8,) bool: True for the legs not in ``lost`` (leg indices 0..7)."""
    mask = np.ones(8, dtype=bool)
    mask[list(lost)] = False
    return mask


def rolling_offsets(order: tuple[int, ...], n_swing: int) -> tuple[np.ndarray, float]:
    """Phase offsets (8,) and duty of the rolling pattern: ``order[j]`` lifts at phi = j/n, w = ``n_swing`` swing at once."""
    n = len(order)
    duty = (n - n_swing) / n
    offsets = np.zeros(8)
    for j, leg in enumerate(order):
        offsets[leg] = (duty - j / n) % 1.0
    return offsets, duty


def swing_sets(order: tuple[int, ...], n_swing: int) -> list[frozenset[int]]:
    """The legs in swing in each of the n slots of the cycle (slot k: phi in [k/n, (k+1)/n))."""
    n = len(order)
    return [frozenset(order[(k - j) % n] for j in range(n_swing)) for k in range(n)]


_CACHE: dict[tuple, FaultPattern] = {}
_SHORTLIST = 6  # orders per w, best at neutral, that are also planned at the design speed


def fault_pattern(lost, neutral_xy: np.ndarray, swing_time_s: float, params: GaitParams, reach: Reach | None = None) -> FaultPattern:
    """The re-phased pattern for the legs not in ``lost`` (module docstring); ValueError if fewer than MIN_LEGS remain.

    ``neutral_xy`` (8, 2) [m]: the neutral feet; ``swing_time_s``: each foot's swing time [s]; the body
    shift limits, the margin to keep and the speed limits come from ``params``; with ``reach`` the
    body shifts keep the stance feet within it where they can. Cached: the search
    runs once per lost set and setting.
    """
    lost = tuple(sorted({int(i) for i in lost}))
    working = [i for i in range(8) if i not in lost]
    if len(working) < MIN_LEGS:
        raise ValueError(f"{len(lost)} legs lost; at most {8 - MIN_LEGS} can be (a statically stable gait needs {MIN_LEGS} legs)")
    neutral_xy = np.asarray(neutral_xy, dtype=float)
    p = params
    key = (lost, neutral_xy.tobytes(), swing_time_s, p.max_body_shift_m, p.body_shift_speed_mps, p.fault_min_margin_m,
           p.max_speed_mps, p.max_stride_m, p.max_swing_speed_mps, p.swing_end_velocity_frac, reach and repr(reach))
    if key not in _CACHE:
        _CACHE[key] = _search(working, neutral_xy, swing_time_s, p, reach)
    return _CACHE[key]


def _search(working: list[int], neutral_xy: np.ndarray, swing_time_s: float, p: GaitParams, reach: Reach | None) -> FaultPattern:
    n = len(working)
    grid = shift_grid(p.max_body_shift_m)
    grids: dict[frozenset[int], np.ndarray] = {}

    def polygon_margins(stance: frozenset[int]) -> np.ndarray:
        if stance not in grids:
            grids[stance] = margin_grid(grid, support_polygon(neutral_xy[sorted(stance)]), exact_outside=False)
            if reach is not None:
                legs = np.isin(np.arange(8), sorted(stance))
                grids[stance] -= REACH_PENALTY_M * out_of_reach(reach, neutral_xy[None, :, :] - grid[:, None, :], legs)
        return grids[stance]

    best: tuple[float, tuple[int, ...], int] | None = None  # (least margin, order, w); ties go to the smaller w (more support)
    for w in range(n // 2, 0, -1):
        cycle_s = swing_time_s * n / w
        steps = np.full(n, p.body_shift_speed_mps * cycle_s / n)
        scored = []
        for rest in itertools.permutations(working[1:]):
            order = (working[0], *rest)
            swings = swing_sets(order, w)
            if any((a, b) in ADJACENT for s in swings for a in s for b in s):
                continue
            stance = [frozenset(working) - s for s in swings]
            margins = np.stack([np.minimum(polygon_margins(stance[k - 1]), polygon_margins(stance[k])) for k in range(n)])
            idx, least = best_shifts(margins, grid, steps)
            scored.append((round(least, 4), round(float(margins[np.arange(n), idx].mean()), 4), order))
        scored.sort(key=lambda item: (-item[0], -item[1]))  # stable: ties keep the enumeration order
        for neutral_margin, _, order in scored[:_SHORTLIST]:
            least = min(neutral_margin, _margin_at_speed(order, w, cycle_s, neutral_xy, p, reach))
            if best is None or least > best[0] + 1e-9 or (best[2] != w and least > best[0] - 1e-9):
                best = (least, order, w)
        if best is not None and best[2] == w and best[0] >= p.fault_min_margin_m:
            break  # the fastest w that keeps the margin
    assert best is not None  # w = 1 always has an order (no two legs swing together)
    least, order, w = best
    offsets, duty = rolling_offsets(order, w)
    return FaultPattern(Pattern(f"rolling{n}x{w}", offsets, duty, swing_time_s * n / w), order, w, least)


def _margin_at_speed(order: tuple[int, ...], w: int, cycle_s: float, neutral_xy: np.ndarray, p: GaitParams,
                     reach: Reach | None) -> float:
    """The planned margin of the pattern walking straight ahead as fast as its limits allow (the longest forward stride)."""
    offsets, duty = rolling_offsets(order, w)
    ahead = limit_twist(np.array([p.max_speed_mps, 0.0, 0.0]), neutral_xy, duty, cycle_s, p)
    legs = np.isin(np.arange(8), order)
    return shift_schedule(offsets, duty, cycle_s, legs, neutral_xy, ahead, p.swing_end_velocity_frac, p.max_body_shift_m,
                          p.body_shift_speed_mps, reach=reach).margin_m


ONE_SIDE_TURN_DEG = 48.0  # intact front/rear coxa turned along the body (its limit is 50 deg; 2 deg of headroom)
ONE_SIDE_OUT_M = 0.03  # intact middle feet placed this much further out (the body shifts towards them)
ONE_SIDE_SETTINGS = {"max_body_shift_m": 0.10, "fault_swing_time_s": 0.20, "fault_max_swing_speed_mps": 0.80}


def one_side(lost) -> str | None:
    """"L" or "R" when ``lost`` is exactly three legs of that side (legs 0..3 left, 4..7 right), else None."""
    lost = {int(i) for i in lost}
    if len(lost) != 3:
        return None
    if lost <= {0, 1, 2, 3}:
        return "L"
    if lost <= {4, 5, 6, 7}:
        return "R"
    return None


def one_side_neutral(geom: LegGeometry, neutral: np.ndarray, lost) -> np.ndarray:
    """Neutral feet (8, 3) for three legs lost on one side: the intact side's front and rear feet turned along the body
    towards the lost side's last leg, its middle feet placed ``ONE_SIDE_OUT_M`` further out (module docstring)."""
    side = one_side(lost)
    out = np.array(neutral, dtype=float)
    if side is None:
        return out
    intact = (4, 5, 6, 7) if side == "L" else (0, 1, 2, 3)
    sign = 1.0 if side == "L" else -1.0  # the turn towards the lost side: counter-clockwise for the right front leg
    turn = {intact[0]: sign * ONE_SIDE_TURN_DEG, intact[3]: -sign * ONE_SIDE_TURN_DEG}
    for leg in intact:
        rel = out[leg, :2] - geom.mount[leg, :2]
        radius = math.hypot(rel[0], rel[1]) + (ONE_SIDE_OUT_M if leg in intact[1:3] else 0.0)
        angle = math.atan2(rel[1], rel[0]) + math.radians(turn.get(leg, 0.0))
        out[leg, :2] = geom.mount[leg, :2] + radius * np.array([math.cos(angle), math.sin(angle)])
    return out


def one_side_params(params: GaitParams) -> GaitParams:
    """``params`` with the body shift, swing time and swing-speed limit of the one-side wave (``ONE_SIDE_SETTINGS``);
    a setting the description asks for beyond them is kept."""
    from dataclasses import replace

    return replace(params, **{k: max(v, getattr(params, k)) if k != "fault_swing_time_s" else min(v, getattr(params, k))
                              for k, v in ONE_SIDE_SETTINGS.items()})


def one_side_pattern(lost, neutral_xy: np.ndarray, params: GaitParams, reach: Reach | None = None) -> FaultPattern:
    """The wave for three legs lost on one side: that side's last leg, then the intact side rear to front, one in swing.

    ``params``: ``one_side_params``' (its swing time sets the cycle); the margin reported is the planned one
    walking straight ahead at the longest stride, negative (module docstring).
    """
    side = one_side(lost)
    if side is None:
        raise ValueError(f"not three legs of one side: {sorted(lost)}")
    own = [i for i in ((0, 1, 2, 3) if side == "L" else (4, 5, 6, 7)) if i not in {int(j) for j in lost}]
    intact = (7, 6, 5, 4) if side == "L" else (3, 2, 1, 0)
    order = (own[0], *intact)
    offsets, duty = rolling_offsets(order, 1)
    cycle_s = params.fault_swing_time_s * len(order)
    margin = _margin_at_speed(order, 1, cycle_s, np.asarray(neutral_xy, dtype=float), params, reach)
    return FaultPattern(Pattern("wave5", offsets, duty, cycle_s), order, 1, margin)


def drag_q(geom: LegGeometry, leg: int, fold: np.ndarray, walk_heading_rad: float | None) -> np.ndarray:
    """The pose (3,) [rad] commanded to a lost leg that cannot be lifted (its femur limp): it drags on the floor.

    The coxa turns the leg to trail behind the walking direction (``walk_heading_rad`` in the body
    frame; None: standing, the coxa straight), as far as its limits allow, so the foot is towed
    along the leg rather than scraped sideways; femur and tibia are told the folded pose (the
    femur cannot hold it, the tibia tucks the foot in).
    """
    q = np.array(fold, dtype=float)
    if walk_heading_rad is not None:
        trail = (walk_heading_rad + math.pi - float(geom.yaw[leg]) + math.pi) % (2 * math.pi) - math.pi
        q[0] = float(np.clip(trail, geom.lower[0], geom.upper[0]))
    else:
        q[0] = float(np.clip(0.0, geom.lower[0], geom.upper[0]))
    return q


def clearance_m(geom: LegGeometry, body_height_m: float, foot_ball_m: float) -> float:
    """Height [m] of the folded foot's ball above a flat floor with the body level at ``body_height_m``."""
    f, t = geom.femur, geom.tibia
    q = folded_q(geom)
    z = f * math.sin(q[1]) + t * math.sin(q[1] + q[2])
    return body_height_m + z - foot_ball_m
