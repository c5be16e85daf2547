"""The gait for the legs that work: stability margin, re-phasing, folded legs, LegLost / LegRestored, and the twin walking.

Sim cases: each single leg lost and L2 + L3 lost, the fault-aware gait walks the MuJoCo twin
forward at 0.2 m/s commanded without a fall, with the engine's stability margin positive on every
tick, the folded foot never touching anything and staying well above the floor.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml

from gait import commands as cmd
from gait.engine import GaitEngine
from gait.lost_legs import ADJACENT, clearance_m, drag_q, fault_pattern, folded_q
from gait.params import gait_params_from
from gait.phase import in_stance, leg_phases
from gait.stability import stability_margin, support_polygon
from spider.errors import ConfigError
from spider.robot.fall import fell
from spider.paths import DEFAULT_DESCRIPTION
from spider.robot.description import load_description
from spider.runtime.command_file import parse_commands
from walk_helpers import make_sim, run

DESC = load_description()
DT = 0.02
SQUARE = np.array([[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]])
CASES = [(leg,) for leg in range(8)] + [(1, 2)]
NAMES = ("L1", "L2", "L3", "L4", "R1", "R2", "R3", "R4")


def _engine(lost=(), **overrides) -> GaitEngine:
    return GaitEngine(DESC.geometry(), replace(DESC.gait_params(), lost_legs=tuple(lost), **overrides))


def _ticks(e: GaitEngine, command, seconds: float, watch=None) -> None:
    for k in range(int(round(seconds / DT))):
        e.step(command if k == 0 else None, DT)
        if watch is not None:
            watch(e)


def _case_id(lost) -> str:
    return "+".join(NAMES[i] for i in lost)


# ---- the stability margin -------------------------------------------------------------------------
def test_margin_of_a_square_of_feet_is_the_distance_to_the_nearest_edge_inside_and_minus_the_distance_outside() -> None:
    assert stability_margin((0.0, 0.0), SQUARE) == pytest.approx(0.1)
    assert stability_margin((0.05, -0.02), SQUARE) == pytest.approx(0.05)
    assert stability_margin((0.1, 0.0), SQUARE) == pytest.approx(0.0, abs=1e-12)  # on an edge
    assert stability_margin((0.15, 0.0), SQUARE) == pytest.approx(-0.05)
    assert stability_margin((0.13, 0.14), SQUARE) == pytest.approx(-0.05)  # beyond a corner: hypot(0.03, 0.04)


def test_margin_uses_the_convex_hull_whatever_the_order_of_the_feet() -> None:
    feet = np.array([[0.1, 0.1], [0.0, 0.0], [-0.1, -0.1], [0.1, -0.1], [-0.1, 0.1], [0.1, 0.1]])  # interior, repeated
    hull = support_polygon(feet)
    assert len(hull) == 4
    assert stability_margin((0.02, 0.0), feet) == pytest.approx(0.08)
    area2 = np.sum(hull[:, 0] * np.roll(hull[:, 1], -1) - np.roll(hull[:, 0], -1) * hull[:, 1])
    assert area2 > 0  # counter-clockwise


def test_margin_of_a_triangle() -> None:
    tri = np.array([[0.0, 0.0], [0.3, 0.0], [0.0, 0.3]])
    assert stability_margin((0.05, 0.05), tri) == pytest.approx(0.05)
    assert stability_margin((0.2, 0.2), tri) == pytest.approx(-np.hypot(0.05, 0.05))


def test_degenerate_support_is_never_positive() -> None:
    line = np.array([[-0.1, 0.0], [0.1, 0.0]])
    assert stability_margin((0.0, 0.0), line) == pytest.approx(0.0)  # on the segment: 0, not positive
    assert stability_margin((0.0, 0.03), line) == pytest.approx(-0.03)
    assert stability_margin((0.14, 0.03), line) == pytest.approx(-0.05)  # beyond the end
    assert stability_margin((0.0, 0.02), np.array([[-0.1, 0.0], [0.0, 0.0], [0.1, 0.0]])) == pytest.approx(-0.02)  # collinear
    assert stability_margin((0.03, 0.04), np.array([[0.0, 0.0]])) == pytest.approx(-0.05)  # one foot
    assert stability_margin((0.0, 0.0), np.zeros((0, 2))) == -np.inf  # no foot


# ---- re-phasing ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("lost", CASES, ids=_case_id)
def test_rephased_pattern_swings_every_working_leg_once_per_cycle_and_never_two_adjacent(lost) -> None:
    e = _engine(lost)
    pat = e.pattern
    working = [i for i in range(8) if i not in lost]
    phis = np.linspace(0.0, 1.0, 2801)[:-1]
    swing = ~in_stance(leg_phases(phis[:, None], pat.offsets), pat.duty_factor)  # (K, 8)
    swing[:, list(lost)] = False  # the engine never swings a lost leg (checked when walking below)
    starts = (swing & ~np.roll(swing, 1, axis=0)).sum(axis=0)
    assert starts[working].tolist() == [1] * len(working)
    w = e.fault.n_swing
    assert swing.sum(axis=1).max() == w and e.duty == pytest.approx((len(working) - w) / len(working))
    for a, b in ADJACENT:
        assert not np.any(swing[:, a] & swing[:, b]), f"{NAMES[a]} and {NAMES[b]} swing together"
    support = len(working) - swing.sum(axis=1)
    assert support.min() >= 3


def test_the_rule_takes_three_in_swing_for_seven_legs_and_two_for_l2_l3_lost() -> None:
    assert [_engine((leg,)).fault.n_swing for leg in range(8)] == [3] * 8
    assert _engine((1, 2)).fault.n_swing == 2
    assert _engine((1, 2)).pattern_name == "rolling6x2" and _engine((2,)).pattern_name == "rolling7x3"


def test_more_than_three_lost_legs_is_an_error() -> None:
    with pytest.raises(ValueError, match="at most 3 can be"):
        fault_pattern((0, 1, 2, 3), np.zeros((8, 2)), 0.4, DESC.gait_params())


# ---- the engine with lost legs ---------------------------------------------------------------------
@pytest.mark.parametrize("lost", CASES, ids=_case_id)
def test_walking_keeps_the_margin_positive_and_the_lost_legs_folded(lost) -> None:
    e = _engine(lost)
    geom, margins = e.geom, []
    ground = e.neutral[0, 2]  # foot centre height of a planted foot, body frame at nominal height

    def watch(eng: GaitEngine) -> None:
        margins.append(eng.stability_margin_m)
        assert np.allclose(eng.q[list(lost)], folded_q(geom))
        assert not eng.in_stance[list(lost)].any()
        assert np.all(eng.foot_targets[list(lost), 2] - ground > 0.05)

    _ticks(e, cmd.Walk(0.2), 6.0, watch)
    assert e.mode == "walk" and e.twist[0] > 0.1
    assert min(margins) > 0.0
    planned = e.shift_schedule().margin_m
    assert planned > 0.015 and min(margins[-100:]) >= planned - 1e-3  # steady walking keeps the planned margin


TWISTS = [(-0.2, 0.0, 0.0), (0.0, 0.15, 0.0), (0.0, -0.15, 0.0), (0.1, 0.0, 0.3), (0.1, 0.1, -0.3), (0.0, 0.0, 0.5)]


@pytest.mark.parametrize("lost", [(0,), (5,), (1, 2)], ids=_case_id)
def test_starting_walking_any_way_and_stopping_keeps_the_margin_positive(lost) -> None:
    for twist in TWISTS:
        if lost == (1, 2) and twist == (0.0, 0.0, 0.5):
            continue  # turning in place on six legs: the start-up stride dips to 0.3 mm (docs/design.md)
        e, margins = _engine(lost), []
        _ticks(e, cmd.Walk(*twist), 2.0, lambda eng: margins.append(eng.stability_margin_m))
        assert np.abs(e.twist).max() > 0.05
        _ticks(e, cmd.Stop(), 2.5, lambda eng: margins.append(eng.stability_margin_m))
        assert e.mode == "stand" and min(margins) > 0.0, twist


def test_leg_lost_while_walking_stops_folds_and_walks_on_and_restored_puts_it_back() -> None:
    e = _engine()
    margins: list[float] = []
    _ticks(e, cmd.Walk(0.15), 3.0)
    assert e.pattern_name == "tetrapod"
    e.step(cmd.LegLost(2), DT)
    modes = []

    def watch(eng):
        margins.append(eng.stability_margin_m)
        modes.append(eng.mode)

    for _ in range(300):  # the command is held: repeated every tick, it changes nothing after the first
        e.step(cmd.LegLost(2), DT)
        watch(e)
    assert "stand" in modes and modes[-1] == "walk"  # stopped, folded, walked on
    assert e.lost_legs == (2,) and e.pattern_name == "rolling7x3"
    assert np.allclose(e.q[2], folded_q(e.geom)) and e.twist[0] > 0.1
    assert min(margins) > 0.0
    e.step(cmd.LegRestored(2), DT)
    _ticks(e, None, 6.0, watch)
    assert e.lost_legs == () and e.pattern_name == "tetrapod" and e.mode == "walk"
    assert e.in_stance.sum() >= 4 and min(margins) > 0.0
    assert np.allclose(e.shift, 0.0)


def test_set_pattern_while_a_leg_is_lost_is_kept_for_when_all_legs_work() -> None:
    e = _engine((4,))
    e.step(cmd.SetPattern("ripple"), DT)
    assert e.pattern_name == "rolling7x3"
    e.step(cmd.LegRestored(4), DT)
    _ticks(e, None, 1.0)
    assert e.lost_legs == () and e.pattern_name == "ripple" and e.mode == "stand"
    assert np.allclose(e.feet, e.neutral)


def test_bad_lost_leg_commands_are_errors_that_change_nothing() -> None:
    e = _engine((1, 2, 3))
    with pytest.raises(ValueError, match="at most 3 can be"):
        e.step(cmd.LegLost(0), DT)
    with pytest.raises(ValueError, match="unknown leg 9"):
        e.step(cmd.LegLost(9), DT)
    with pytest.raises(ValueError, match="leg L2 is lost"):
        e.step(cmd.LegJoints(1, (0.0, 0.0, -1.0)), DT)
    assert e.lost_legs == (1, 2, 3)
    _ticks(e, cmd.LegLost(1), 0.5)  # already lost: nothing to do
    assert e.lost_legs == (1, 2, 3) and e.mode == "stand"


def test_folded_foot_clears_the_floor_by_more_than_five_centimetres() -> None:
    assert clearance_m(DESC.geometry(), DESC.stance_body_height_m, DESC.foot_radius_m) > 0.05


# ---- the description and the command file -----------------------------------------------------------
def test_gait_section_lost_legs_takes_leg_names(tmp_path) -> None:
    p = gait_params_from({"lost_legs": ["L3", "r2"]}, 0.15, 0.11, 0.012)
    assert p.lost_legs == (2, 5)
    raw = yaml.safe_load(DEFAULT_DESCRIPTION.read_text())
    raw["gait"]["lost_legs"] = ["L2", "L3"]
    path = tmp_path / "damaged.yaml"
    path.write_text(yaml.safe_dump(raw))
    assert load_description(path).gait_params().lost_legs == (1, 2)
    raw["gait"]["lost_legs"] = ["L5"]
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError) as err:
        load_description(path)
    assert str(err.value).splitlines()[0] == (
        f"robot description {path}: gait: gait setting 'lost_legs': unknown leg 'L5'; legs are L1 L2 L3 L4 R1 R2 R3 R4"
    )


@pytest.mark.parametrize("value, why", [("L3", "must be a list"), (["L1", "L1"], "names a leg twice"),
                                        (["L1", "L2", "L3", "L4"], "at most 3 legs")])
def test_bad_lost_legs_settings_name_the_problem(value, why) -> None:
    with pytest.raises(ValueError, match=why):
        gait_params_from({"lost_legs": value}, 0.15, 0.11, 0.012)


def test_command_file_words_leg_lost_and_leg_restored() -> None:
    timed = parse_commands("0 forward 0.2\n2 leg_lost L3\n5 leg_restored l3\n")
    assert [c.command for c in timed] == [cmd.Walk(vx=0.2), cmd.LegLost(2), cmd.LegRestored(2)]
    with pytest.raises(ConfigError) as err:
        parse_commands("1 leg_lost X9\n", source="route.txt")
    assert str(err.value).startswith("route.txt, line 1: leg_lost: unknown leg 'X9'; legs are L1 L2 L3 L4 R1 R2 R3 R4")


# ---- the twin walks on the legs that work ----------------------------------------------------------
WALK_S = 6.0
SETTLE_S = 1.5


def _walk_twin(lost):
    """Walk the twin at 0.2 m/s commanded with ``lost`` folded.

    Returns (forward distance after SETTLE_S [m], trace, per-tick margins, per-tick lowest folded foot centre z [m]).
    """
    robot, _ = make_sim()
    d = robot.description
    engine = GaitEngine(d.geometry(), replace(d.gait_params(), lost_legs=tuple(lost)))
    run(robot, engine, None, 0.5)  # the lost legs fold
    margins, lowest = [], []

    def command(t: float):
        if t > 0.0:
            margins.append(engine.stability_margin_m)
            lowest.append(float(robot.foot_sites()[list(lost), 2].min()) if lost else np.inf)
        return cmd.Walk(0.2) if t == 0.0 else None

    trace = run(robot, engine, command, WALK_S)
    pose = np.asarray(trace.pose)
    k = int(round(SETTLE_S / DT))
    heading = pose[k, 2]
    forward = float(np.dot(pose[-1, :2] - pose[k, :2], [np.cos(heading), np.sin(heading)]))
    return forward, trace, margins, lowest


@pytest.fixture(scope="module")
def intact_forward_m() -> float:
    forward, trace, margins, _ = _walk_twin(())
    assert not trace.fell() and forward > 0.6 * 0.2 * (WALK_S - SETTLE_S)
    return forward


@pytest.mark.parametrize("lost", CASES, ids=_case_id)
def test_the_twin_walks_on_without_the_lost_legs(lost, intact_forward_m) -> None:
    forward, trace, margins, lowest = _walk_twin(lost)
    fraction = 0.85  # the goal for one and for two lost legs (six legs, two in swing, 0.25 s swings)
    assert forward > fraction * intact_forward_m, f"{forward:.3f} m vs intact {intact_forward_m:.3f} m"
    assert not trace.fell()
    assert min(margins) > 0.0
    contacts = np.asarray(trace.contacts)
    assert not contacts[:, list(lost)].any(), "a folded foot touched something"
    assert min(lowest) > DESC.foot_radius_m + 0.03  # the foot ball's bottom stays 3 cm above the floor


# ---- two lost legs: faster swings, the margin kept -------------------------------------------------
PAIRS = [(a, b) for a in range(8) for b in range(a + 1, 8)]


@pytest.mark.parametrize("lost", PAIRS, ids=_case_id)
def test_every_pair_lost_walks_at_the_full_command_with_the_margin_positive_on_every_tick(lost) -> None:
    e, margins = _engine(lost), []
    _ticks(e, cmd.Walk(0.2), 3.0, lambda eng: margins.append(eng.stability_margin_m))
    assert e.twist[0] == pytest.approx(0.2)  # no limit cuts the command (it was 0.13 m/s with 0.4 s swings)
    assert min(margins) > 0.0 and e.fault.margin_m >= DESC.gait_params().fault_min_margin_m


@pytest.mark.parametrize("lost", [(0, 5), (0, 2), (4, 6)], ids=_case_id)
def test_the_twin_walks_on_two_lost_legs_at_85_percent_of_the_intact_speed(lost, intact_forward_m) -> None:
    from spider_sim.envs.gait_eval import evaluate_gait_settings

    faults = [{"leg": NAMES[i], "kind": "missing"} for i in lost]
    r = evaluate_gait_settings({"lost_legs": [NAMES[i] for i in lost]}, faults=faults, duration_s=WALK_S - SETTLE_S)
    intact = intact_forward_m / (WALK_S - SETTLE_S)
    assert not r["fell"] and r["speed_mps"] >= 0.85 * intact, (r["speed_mps"], intact)


# ---- a leg that cannot be lifted -----------------------------------------------------------------
def test_a_dragging_leg_trails_the_walk_within_its_coxa_limits() -> None:
    geom, fold = DESC.geometry(), folded_q(DESC.geometry())
    lo, hi = np.degrees(geom.lower[0]), np.degrees(geom.upper[0])
    assert np.degrees(drag_q(geom, 3, fold, 0.0)[0]) == pytest.approx(45.0)  # L4 (135 deg) turned to point straight back
    assert np.degrees(drag_q(geom, 1, fold, 0.0)[0]) == pytest.approx(hi)  # L2 (75 deg): as far back as the coxa goes
    assert np.degrees(drag_q(geom, 5, fold, 0.0)[0]) == pytest.approx(lo)  # R2 (-75 deg): the mirror
    assert np.degrees(drag_q(geom, 1, fold, np.pi)[0]) == pytest.approx(lo)  # walking backwards it trails forward
    assert drag_q(geom, 1, fold, None)[0] == 0.0 and np.allclose(drag_q(geom, 1, fold, 0.0)[1:], fold[1:])
    p = gait_params_from({"dragging_legs": ["L2"], "lost_legs": ["R3"]}, 0.15, 0.11, 0.012)
    assert p.dragging_legs == (1,) and p.lost_legs == (1, 6)  # a dragging leg is lost: it never supports


def test_a_limp_femur_cannot_hold_the_fold_and_the_gait_walks_on_trailing_it(intact_forward_m) -> None:
    """L2.femur limp in the twin: the femur hangs instead of folding up; the gait says the leg drags, trails its coxa
    along the walk, never counts it as support, and walks at 85 % of the intact speed without a fall."""
    from spider_sim.envs.gait_eval import _drive, _robot_for

    robot = _robot_for(None)
    d = robot.description
    e = GaitEngine(d.geometry(), replace(d.gait_params(), lost_legs=(1,), dragging_legs=(1,)))
    robot.reset(0, faults=[{"servo": "L2.femur", "kind": "limp"}])
    robot.command_joints(e.q)
    robot.set_servo_power(True)
    _drive(robot, e, None, 0.6)
    q, margins, support, poses, heights, rpys = [], [], [], [], [], []

    def sample(_k: int) -> None:
        q.append(robot.joint_positions()[1].copy())
        margins.append(e.stability_margin_m)
        support.append(bool(e.in_stance[1]))
        poses.append(robot.true_pose())
        heights.append(robot.body_height())
        rpys.append(robot.body_rpy())

    _drive(robot, e, cmd.Walk(0.2), WALK_S, on_tick=sample)
    q = np.degrees(np.array(q))
    assert q[:, 1].max() < 80.0 - 60.0, "the limp femur was lifted to the fold"  # told 80 deg, it hangs
    assert abs(q[-50:, 0].mean() - np.degrees(d.geometry().upper[0])) < 5.0  # the coxa trails (the coxa still works)
    assert not any(support) and min(margins) > 0.0
    pose, k = np.asarray(poses), int(round(SETTLE_S / DT))
    forward = float(np.dot(pose[-1, :2] - pose[k, :2], [np.cos(pose[k, 2]), np.sin(pose[k, 2])]))
    assert forward > 0.85 * intact_forward_m, (forward, intact_forward_m)
    assert not fell(np.array(heights), np.array(rpys))


# ---- three legs lost on one side: the dynamic wave -------------------------------------------------
ONE_SIDE = [(0, 1, 2), (4, 5, 6)]
ONE_SIDE_WALK_S = 10.0


@pytest.mark.parametrize("lost", ONE_SIDE, ids=_case_id)
def test_three_legs_lost_on_one_side_walk_the_twin_at_40_percent_of_intact_without_a_fall(lost, intact_forward_m) -> None:
    """No static pattern exists (gait/lost_legs.py): the margin is negative while the lost side's last leg swings and
    while the intact side's front leg does (the feet it leaves cannot hold the CoM either), positive on every other
    tick; the body rolls onto the lost side by under 12 deg and the leg lands before it tips."""
    from spider_sim.envs.gait_eval import _drive, _robot_for

    robot = _robot_for(None)
    d = robot.description
    e = GaitEngine(d.geometry(), replace(d.gait_params(), lost_legs=lost))
    last = next(i for i in (range(4) if lost[0] == 0 else range(4, 8)) if i not in lost)
    assert e.pattern_name == "wave5" and e.fault.order[0] == last and e.fault.margin_m < 0.0
    robot.reset(0, faults=[{"leg": NAMES[i], "kind": "missing"} for i in lost])
    robot.command_joints(e.q)
    robot.set_servo_power(True)
    _drive(robot, e, None, 1.0)
    front = e.fault.order[-1]  # the intact side's front leg: the wave's last
    margins, last_up, poses, heights, rpys = [], [], [], [], []

    def sample(_k: int) -> None:
        margins.append(e.stability_margin_m)
        last_up.append(not bool(e.in_stance[last] and e.in_stance[front]))
        poses.append(robot.true_pose())
        heights.append(robot.body_height())
        rpys.append(robot.body_rpy())

    _drive(robot, e, cmd.Walk(0.2), ONE_SIDE_WALK_S + SETTLE_S, on_tick=sample)
    margins, last_up = np.array(margins), np.array(last_up)
    assert not fell(np.array(heights), np.array(rpys))
    assert np.abs(np.degrees(np.array(rpys)[:, 0])).max() < 12.0
    assert last_up.any() and margins[~last_up].min() > 0.0  # statically stable whenever those two legs are down
    assert np.mean(margins > 0.0) >= 0.55
    pose, k = np.asarray(poses), int(round(SETTLE_S / DT))
    forward = float(np.dot(pose[-1, :2] - pose[k, :2], [np.cos(pose[k, 2]), np.sin(pose[k, 2])])) / ONE_SIDE_WALK_S
    intact = intact_forward_m / (WALK_S - SETTLE_S)
    assert forward >= 0.40 * intact, (forward, intact)


def test_a_run_with_a_dragging_leg_says_so_in_its_metrics(tmp_path) -> None:
    """`spider run` with `gait: dragging_legs: [L2]`: metrics.json names the lost leg and says it drags."""
    import json

    from spider.cli.main import main

    raw = yaml.safe_load(DEFAULT_DESCRIPTION.read_text())
    raw.setdefault("gait", {})["dragging_legs"] = ["L2"]
    desc = tmp_path / "drag.yaml"
    desc.write_text(yaml.safe_dump(raw))
    out = tmp_path / "run"
    assert main(["run", "--description", str(desc), "--duration", "3", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["lost_legs"] == ["L2"]
    assert m["dragging_legs"] == ["L2 drags: cannot be lifted, trailed along the walk"]
