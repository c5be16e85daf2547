"""The diagnosis (spider_sim/diagnosis.py): a window walked in the twin with a fault switched on is
replayed under every single-fault hypothesis, and the true fault comes first.

Windows are 3 s (the benchmark's are 5 s) with the estimator's noise of spider_sim/diagnosis_walk.py.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gait.commands import Walk
from spider.errors import ConfigError
from spider.robot.description import JOINT_NAMES, load_description
from spider.twin.window import TwinWindow
from spider_sim.diagnosis import Hypothesis, diagnose, hypotheses, relative_motion, replay, scan_terms
from spider_sim.diagnosis_walk import walk_window

DESC = load_description()
WINDOW_S = 3.0


@pytest.fixture(scope="module")
def nominal():
    return walk_window(DESC, "nominal", window_s=WINDOW_S, seed=1)


def window_of(walked) -> TwinWindow:
    return TwinWindow(**walked.fields)


def test_the_hypotheses_are_every_single_fault_with_the_exact_labels(nominal):
    hyps = hypotheses(DESC, window_of(nominal))
    labels = list(dict.fromkeys(h.label for h in hyps))
    servos = [f"{leg}.{joint}" for leg in DESC.leg_names for joint in JOINT_NAMES]
    expected = (["nominal"] + [f"{s} {kind}" for s in servos for kind in ("limp", "stuck")]
                + [f"{leg} missing" for leg in DESC.leg_names] + ["left feet slip", "right feet slip", "all feet slip"]
                + [f"obstacle {side}" for side in ("front", "left", "right", "back")])
    assert labels == expected and len(labels) == 64
    # the robot walked forward: the obstacle in front is tried at 5 distances along the way, the others where it stood
    distances = {side: [h.beyond for h in hyps if h.label == f"obstacle {side}"] for side in ("front", "left", "right", "back")}
    assert distances == {"front": [0.0, 0.25, 0.5, 0.75, 1.0], "left": [1.0], "right": [1.0], "back": [1.0]}


def test_a_stuck_hypothesis_holds_the_joint_angle_at_the_window_start(nominal):
    window = window_of(nominal)
    (stuck,) = [h for h in hypotheses(DESC, window) if h.label == "L2.tibia stuck"]
    q = window.start_qpos[7:].reshape(8, 3)  # the freejoint first, then the 24 hinges in (leg, joint) order
    assert stuck.faults[0].value == pytest.approx(math.degrees(q[1, 2]))


def test_a_fault_the_description_has_is_no_hypothesis(nominal):
    damaged = DESC.with_faults([{"servo": "L2.femur", "kind": "limp"}, {"leg": "R3", "kind": "missing"}])
    labels = {h.label for h in hypotheses(damaged, window_of(nominal))}  # (a set: the obstacle's variants are one)
    assert "L2.femur limp" not in labels and "L2.femur stuck" not in labels and "R3 missing" not in labels
    assert "L2.tibia limp" in labels and len(labels) == 64 - 3


def test_the_descriptions_own_fault_acts_in_every_replay():
    damaged = DESC.with_faults([{"servo": "L2.femur", "kind": "limp"}])
    walked = walk_window(damaged, "nominal", window_s=WINDOW_S, seed=7)  # the damaged twin, nothing new
    window = window_of(walked)
    replays = replay(damaged, window, [Hypothesis("nominal")])
    nominal_twin = replay(DESC, window, [Hypothesis("nominal")])
    error = relative_motion(replays[0]) - relative_motion(walked.true_poses)
    assert np.hypot(error[:, 0], error[:, 1]).max() < 0.001
    off = relative_motion(nominal_twin[0]) - relative_motion(walked.true_poses)
    assert np.hypot(off[:, 0], off[:, 1]).max() > 0.005  # the intact twin would have gone elsewhere


def test_the_replay_is_the_twin_itself(nominal):
    """The same targets from the same start: the nominal replay follows the walked twin to a millimetre
    (servo slew and stall limits, quantisation and PWM latching all in the rollout)."""
    window = window_of(nominal)
    (predicted,) = replay(DESC, window, [Hypothesis("nominal")])
    error = relative_motion(predicted) - relative_motion(nominal.true_poses)
    assert np.hypot(error[:, 0], error[:, 1]).max() < 0.001 and np.abs(error[:, 2]).max() < math.radians(0.1)
    assert relative_motion(nominal.true_poses)[-1, 0] > 0.25  # it did walk (0.1 m/s for 3 s)


def test_the_replay_follows_the_servo_power_off_and_on_again():
    """Limp from 1 s to 2 s (the body sinks, the gait keeps commanding), then the servos hold where the horns are."""
    walked = walk_window(DESC, "nominal", window_s=WINDOW_S, seed=6, power_off=(1.0, 2.0))
    window = window_of(walked)
    assert window.powered.sum() == 100 and not window.powered[50:100].any()
    assert relative_motion(walked.true_poses)[-1, 0] < 0.25  # a limp second costs progress (powered all along: 0.31 m)
    (predicted,) = replay(DESC, window, [Hypothesis("nominal")])
    error = relative_motion(predicted) - relative_motion(walked.true_poses)
    assert np.hypot(error[:, 0], error[:, 1]).max() < 0.001 and np.abs(error[:, 2]).max() < math.radians(0.1)


def test_a_replay_cut_at_checkpoints_is_the_same_replay_and_the_dropped_stop(nominal):
    window = window_of(nominal)
    hyps = [h for h in hypotheses(DESC, window) if h.label in ("nominal", "L1 missing", "R2.femur limp")]
    whole = replay(DESC, window, hyps)
    asked = []

    def drop_the_last(k, poses):
        asked.append((k, poses.shape))
        return np.array([True, True, False])

    cut = replay(DESC, window, hyps, checkpoint=drop_the_last)
    assert asked == [(51, (3, 51, 3)), (101, (3, 101, 3))]  # once a second of the 3 s
    assert np.abs(cut[:2] - whole[:2]).max() < 1e-3  # rollouts restarted from their states: the same physics
    assert np.all(np.isfinite(cut[2, :51])) and np.all(np.isnan(cut[2, 51:]))


def test_a_nominal_walk_is_diagnosed_nominal(nominal):
    ranked = diagnose(DESC, window_of(nominal))
    assert ranked[0][0] == "nominal"
    assert len(ranked) == 64 and sum(p for _, p in ranked) == pytest.approx(1.0)
    assert [p for _, p in ranked] == sorted((p for _, p in ranked), reverse=True)


@pytest.mark.parametrize("truth, command, seed", [
    ("L3.femur limp", Walk(vx=0.1), 2),
    ("R2 missing", Walk(vx=0.15, wz=0.2), 3),
    ("L2.tibia stuck", Walk(vx=0.1), 4),
    ("obstacle front", Walk(vx=0.1), 5),  # a box walked into is a collision, not damage
])
def test_the_injected_fault_is_ranked_first(truth, command, seed):
    walked = walk_window(DESC, truth, command=command, window_s=WINDOW_S, seed=seed)
    ranked = diagnose(DESC, window_of(walked))
    assert ranked[0][0] == truth, ranked[:3]
    assert ranked[0][1] > 0.2


# -- bad input ------------------------------------------------------------------------------------
def bad(window: TwinWindow, **change) -> TwinWindow:
    return dataclasses.replace(window, **change)


@pytest.mark.parametrize("change, message", [
    (lambda w: {"q_targets": w.q_targets[:, :, :2]},
     "diagnosis: window.q_targets must have shape (150, 8, 3), got (150, 8, 2)"),
    (lambda w: {"est_poses": np.where(np.arange(150)[:, None] == 5, np.nan, w.est_poses)},
     "diagnosis: window.est_poses has NaN or infinite values"),
    (lambda w: {"start_qpos": w.start_qpos[:-1]}, "diagnosis: window.start_qpos must have shape (31,), got (30,)"),
    (lambda w: {"t": w.t[::-1].copy()}, "diagnosis: window.t must increase strictly"),
    (lambda w: {"t": w.t[:5], "q_targets": w.q_targets[:5]}, "diagnosis: window.t must be (T,) with T >= 10 ticks, got shape (5,)"),
    (lambda w: {"powered": w.powered[:3]}, "diagnosis: window.powered must have shape (150,), got (3,)"),
])
def test_a_bad_window_is_one_config_error_naming_the_field(nominal, change, message):
    window = window_of(nominal)
    with pytest.raises(ConfigError) as err:
        diagnose(DESC, bad(window, **change(window)))
    assert str(err.value) == message


def test_bad_workers_or_hypotheses_are_one_config_error(nominal):
    window = window_of(nominal)
    with pytest.raises(ConfigError, match=r"^diagnosis: workers must be an integer >= 1, got 0$"):
        diagnose(DESC, window, workers=0)
    with pytest.raises(ConfigError, match=r"^diagnosis: hypotheses must be a non-empty list of Hypothesis$"):
        diagnose(DESC, window, hypotheses=["L1 missing"])
    with pytest.raises(ConfigError, match=r"^diagnosis: the window has no 't' \(a spider.twin.window.TwinWindow is expected\)$"):
        diagnose(DESC, object())


# -- the scan term --------------------------------------------------------------------------------
def test_the_window_carries_the_scans_of_its_span_and_the_map(nominal):
    window = window_of(nominal)
    stamps = [stamp for stamp, _ in window.scans]
    assert len(stamps) >= 5 * WINDOW_S - 1  # the twin's lidar turns at 5.5 Hz
    assert window.t[0] - 0.2 <= stamps[0] and stamps[-1] <= window.t[-1]
    assert window.grid is not None and not (np.asarray(window.grid.data) > 50).any()  # the open floor: no walls


def test_the_box_walked_into_is_in_the_scan_and_only_the_obstacle_in_front_explains_it():
    walked = walk_window(DESC, "obstacle front", window_s=WINDOW_S, seed=5)
    window = window_of(walked)
    hyps = hypotheses(DESC, window)
    predicted = replay(DESC, window, hyps)
    terms = scan_terms(DESC, window, hyps, predicted)
    front = max(term for h, term in zip(hyps, terms) if h.label == "obstacle front")
    others = max(term for h, term in zip(hyps, terms) if h.label != "obstacle front")
    assert front > others + 5.0, (front, others)  # its echo lies on the front slab, nowhere else
    damage = [term for h, term in zip(hyps, terms) if h.faults]
    assert max(damage) - min(damage) < 0.5  # no fault explains a box in an empty map: the term does not pick among them
    # without the map a wall not mapped yet and a new box look alike: no term
    assert np.all(scan_terms(DESC, dataclasses.replace(window, grid=None), hyps, predicted) == 0.0)


def test_without_anything_to_see_the_scan_term_says_nothing(nominal):
    window = window_of(nominal)
    hyps = [h for h in hypotheses(DESC, window) if h.obstacle is None]
    terms = scan_terms(DESC, window, hyps, replay(DESC, window, hyps))
    assert np.all(terms == 0.0) or np.ptp(terms) == 0.0  # no returns on the open floor: every hypothesis alike


def test_a_wall_in_the_map_scores_the_pose_that_sees_it_where_it_is():
    """The likelihood field itself: returns on a mapped wall fit the pose they were taken from, and not one 10 cm off."""
    from slam.map_io import GridMap
    from spider_sim.diagnosis_scan import distance_field, scan_log_likelihoods

    data = np.zeros((100, 100), dtype=np.int8)
    data[:, 60] = 100  # a wall at x = 3.0 m (cells of 5 cm from x = 0)
    field = distance_field(GridMap(data, 0.05, (0.0, 0.0, 0.0)))
    angles = np.linspace(-0.5, 0.5, 21)
    ranges = (3.0 + 0.025 - 1.0) / np.cos(angles)  # from (1, 2.5), facing the wall's near face
    scan = dataclasses.make_dataclass("Scan", ["stamp", "angles", "ranges", "offsets"])(0.0, angles, ranges, np.zeros(21))
    t = np.array([0.0, 0.1])
    at = np.array([[1.0, 2.5, 0.0]] * 2)
    off = at + [0.1, 0.0, 0.0]
    ll = scan_log_likelihoods(scan, t, np.stack([at, off]), [None, None], field, np.zeros(3), 0.15, 12.0, (0.05, 0.5))
    assert ll[0] > ll[1] + 5.0
