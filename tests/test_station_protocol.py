"""The station's message checks and the panel command source, without a browser (fast)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gait.kinematics import foot_positions
from gait.params import gait_params_from
from spider.runtime.command_source import CommandStack
from spider.robot.description import load_description, neutral_joints
from spider.station import protocol
from spider.station.panel_source import STOP_HOLD_S, WATCHDOG_S, PanelSource
from spider.station.server import limits_for
from spider.runtime.vocabulary import GlobalLocalize, Goal, LegFoot, LegJoints, LidarMode, Posture, ServoPower, SetMapping, SetPattern, Stop, Walk

DESC = load_description()
PARAMS = gait_params_from(DESC.gait_defaults, DESC.stance_foot_radius_m, DESC.stance_body_height_m, DESC.foot_radius_m)
LIMITS = limits_for(DESC, PARAMS)


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def panel():
    clock = Clock()
    return PanelSource(DESC.geometry(), clock=clock), clock


@pytest.mark.parametrize("raw, kind", [
    (b"\x00\xff", "binary"), ("{", "not_json"), ('{"walk": 1}', "wrong_shape"), ('["walk", [1, 2]]', "wrong_shape"),
    ('["teleport", {}]', "unknown_type"), ('["walk", {"vx": 0.1, "vy": 0}]', "missing_field"),
    ('["walk", {"vx": 0.1, "vy": 0, "wz": 0, "x": 1}]', "unknown_field"), ('["walk", {"vx": "1", "vy": 0, "wz": 0}]', "wrong_type"),
    ('["walk", {"vx": true, "vy": 0, "wz": 0}]', "wrong_type"), ('["walk", {"vx": NaN, "vy": 0, "wz": 0}]', "not_finite"),
    ('["walk", {"vx": -Infinity, "vy": 0, "wz": 0}]', "not_finite"), ('["walk", {"vx": 0.31, "vy": 0, "wz": 0}]', "out_of_range"),
    ('["walk", {"vx": 0.25, "vy": 0.25, "wz": 0}]', "out_of_range"), ('["walk", {"vx": 0, "vy": 0, "wz": 1.5}]', "out_of_range"),
    ('["leg_joints", {"leg": 0, "q": [0, 0, 4]}]', "out_of_range"), ('["leg_joints", {"leg": 8, "q": [0, 0, 0]}]', "out_of_range"),
    ('["leg_joints", {"leg": 0, "q": [0, 0]}]', "wrong_type"), ('["leg_foot", {"leg": 1.5, "xyz": [0, 0, 0]}]', "wrong_type"),
    ('["leg_foot", {"leg": 0, "xyz": [2, 0, 0]}]', "out_of_range"), ('["pattern", {"name": "gallop"}]', "out_of_range"),
    ('["power", {"on": 1}]', "wrong_type"), ('["posture", {"height_m": 0.5, "roll": 0, "pitch": 0}]', "out_of_range"),
    ('["lidar_mode", {"rate_hz": 100, "sector": null}]', "out_of_range"), ('["lidar_mode", {"rate_hz": null, "sector": [1, 0]}]', "out_of_range"),
    ('["goal", {"x": 1e9, "y": 0}]', "out_of_range"), ('["set_pose", {"x": 0, "y": 0, "yaw": null}]', "missing_field"),
    ('["stop", {"pad": "' + "x" * 5000 + '"}]', "oversized"),
])
def test_bad_messages_are_rejected_with_their_reason(raw, kind):
    with pytest.raises(protocol.Rejected) as exc:
        protocol.decode(raw, LIMITS)
    assert exc.value.kind == kind


def test_good_messages_decode_to_plain_checked_values():
    assert protocol.decode('["walk", {"vx": 0.1, "vy": -0.05, "wz": 0.3}]', LIMITS) == ("walk", {"vx": 0.1, "vy": -0.05, "wz": 0.3})
    assert protocol.decode('["goal", {"x": 1, "y": 2}]', LIMITS) == ("goal", {"x": 1.0, "y": 2.0, "yaw": None})
    k, p = protocol.decode('["lidar_mode", {"rate_hz": 7, "sector": [-1.5708, 1.5708]}]', LIMITS)
    assert p["rate_hz"] == 7.0 and p["sector"] == (-1.5708, 1.5708)
    assert json.loads(protocol.encode("x", {"a": 1})) == ["x", {"a": 1}]
    with pytest.raises(ValueError):
        protocol.encode("x", {"a": math.nan})  # NaN never goes out


def test_panel_holds_walk_latest_wins_one_shots_pass_once_and_events_go_to_the_loop():
    src, clock = panel()
    assert src.command(0.0) is None  # idle: another source may drive
    src.submit("walk", {"vx": 0.1, "vy": 0.0, "wz": 0.0})
    src.submit("walk", {"vx": 0.2, "vy": 0.0, "wz": 0.1})
    assert src.command(0.0) == Walk(0.2, 0.0, 0.1)
    src.submit("pattern", {"name": "wave"})
    src.submit("posture", {"height_m": 0.1, "roll": 0.0, "pitch": 0.05})
    assert [src.command(0.0) for _ in range(3)] == [SetPattern("wave"), Posture(0.1, 0.0, 0.05), Walk(0.2, 0.0, 0.1)]
    src.submit("mapping", {"on": False})
    src.submit("lidar_mode", {"rate_hz": 7.0, "sector": None})
    src.submit("goal", {"x": 1.0, "y": 2.0, "yaw": None})
    src.submit("global_localize", {})
    assert src.events() == [SetMapping(False), LidarMode(7.0, None), Goal(1.0, 2.0, None), GlobalLocalize()]
    assert src.events() == []
    src.submit("stop", {})
    assert src.command(0.0) == Stop()
    clock.t += STOP_HOLD_S + 0.01
    assert src.command(0.0) is None


def test_servo_power_off_is_held_and_on_is_given_once():
    src, _ = panel()
    src.submit("power", {"on": False})
    assert src.command(0.0) == ServoPower(False) and src.command(0.0) == ServoPower(False)
    src.submit("power", {"on": True})
    assert src.command(0.0) == ServoPower(True)
    assert src.command(0.0) is None


def test_the_watchdog_stops_a_quiet_or_gone_page():
    src, clock = panel()
    src.submit("walk", {"vx": 0.1, "vy": 0.0, "wz": 0.0})
    clock.t += WATCHDOG_S - 0.05
    assert src.command(0.0) == Walk(0.1)
    src.heard()  # heartbeat
    clock.t += WATCHDOG_S - 0.05
    assert src.command(0.0) == Walk(0.1)
    clock.t += 0.1
    assert src.command(0.0) == Stop() and src.watchdog_trips == 1
    src.submit("walk", {"vx": 0.1, "vy": 0.0, "wz": 0.0})
    src.controller_gone()
    assert src.command(0.0) == Stop() and src.watchdog_trips == 2


def test_a_foot_target_out_of_reach_is_clamped_to_a_reachable_point_and_reported():
    src, _ = panel()
    geom = DESC.geometry()
    neutral = foot_positions(geom, neutral_joints(DESC))
    near = neutral[2] + [0.01, 0.0, 0.02]
    reply = src.submit("leg_foot", {"leg": 2, "xyz": tuple(near)})
    assert not reply["clamped"] and np.allclose(reply["reached"], near, atol=1e-6)
    far = neutral[2] + [0.0, 0.3, 0.0]
    reply = src.submit("leg_foot", {"leg": 2, "xyz": tuple(far)})
    held = src.command(0.0)
    assert reply["clamped"] and isinstance(held, LegFoot) and held.leg == 2
    assert np.linalg.norm(np.asarray(reply["reached"]) - far) > 0.05 and np.allclose(held.xyz_body, reply["reached"])
    src.submit("leg_joints", {"leg": 3, "q": (0.1, 0.2, -1.0)})
    assert src.command(0.0) == LegJoints(3, (0.1, 0.2, -1.0))


def test_in_the_stack_the_panel_is_a_person_its_stop_cancels_navigation():
    class Nav:
        active, handled = True, []

        def handle(self, c):
            self.handled.append(c)
            self.active = False

        def command(self, t):
            return Walk(0.05)

    src, _ = panel()
    nav = Nav()
    stack = CommandStack(persons=[src], navigator=nav)
    assert stack.command(0.0) == Walk(0.05)  # idle panel: the navigator drives
    src.submit("goal", {"x": 1.0, "y": 1.0, "yaw": None})
    src.submit("stop", {})
    assert stack.command(0.02) == Stop()
    assert Goal(1.0, 1.0, None) in nav.handled and not nav.active


def test_views_turn_a_snapshot_into_json_frames_with_no_nan_and_the_servo_clamp_shown():
    from dataclasses import dataclass

    from slam.map_io import GridMap
    from spider.robot.hal import LidarScan
    from spider.robot.servo import ServoLayer
    from spider.station import views
    from spider.runtime.stream import ScanEvent, Snapshot

    @dataclass
    class Loc:  # the shape of the localisation runner's view
        particles: np.ndarray
        pose: np.ndarray

    q = neutral_joints(DESC).copy()
    q[0, 2] = DESC.joint_upper_rad[0, 2] + 0.3  # beyond its limit: the servo layer clamps it
    a = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    r = np.full(8, 2.0)
    r[3] = np.nan
    scan = LidarScan(1.0, a, r, np.zeros(8), np.zeros(8, np.uint8))
    grid = GridMap(np.full((20, 30), -1, np.int8), 0.05, (-0.5, -0.5, 0.0))
    grid.data[5, :] = 100
    snap = Snapshot(t=1.0, tick=50, command=Walk(0.1), source="station", q=q, phases=np.zeros(8), powered=True, pose=np.zeros(3),
                    odom=np.zeros(3), latest_scan=ScanEvent(scan, np.zeros(3), np.eye(3)), scan_seq=1, map=grid, map_seq=1,
                    nav={"plan": np.zeros((3, 2)), "state": "idle", "cost": float("nan")},
                    localization=Loc(np.zeros((1000, 3)), np.ones(3)), status={"overruns": 0, "x": np.float64(np.inf)})
    frames = {k: protocol.encode(k, v) for k, v in {
        "state": views.state(snap, DESC.geometry(), ServoLayer(DESC)), "scan": views.scan(snap), "map": views.grid_map(snap)}.items()}
    state = json.loads(frames["state"])[1]
    assert state["clamped"][0][2] and sum(map(sum, state["clamped"])) == 1
    assert state["command"] == "Walk(vx=0.1, vy=0, wz=0)" and state["nav"]["cost"] is None and state["status"]["x"] is None
    assert len(state["localization"]["particles"]) == 500 and state["localization"]["pose"] == [1.0, 1.0, 1.0]
    assert json.loads(frames["scan"])[1]["ranges"][3] is None
    m = json.loads(frames["map"])[1]
    assert (m["width"], m["height"], m["walls"]) == (30, 20, 30)


def test_cancel_goal_and_drive_settings_are_checked_and_reach_the_loop_and_the_panel():
    from spider.runtime.vocabulary import CancelGoal

    assert protocol.decode('["cancel_goal", {}]', LIMITS) == ("cancel_goal", {})
    with pytest.raises(protocol.Rejected) as exc:
        protocol.decode('["cancel_goal", {"now": true}]', LIMITS)
    assert exc.value.kind == "unknown_field"
    for bad in ('["drive_settings", {"speed_mps": 0.5, "turn_rad_s": 0.5}]', '["drive_settings", {"speed_mps": 0.1, "turn_rad_s": -1}]'):
        with pytest.raises(protocol.Rejected) as exc:
            protocol.decode(bad, LIMITS)
        assert exc.value.kind == "out_of_range"
    src, _ = panel()
    src.submit("cancel_goal", {})
    assert src.events() == [CancelGoal()]
    # what the person set is kept for pages that open later (a reload, a watching page)
    src.submit(*protocol.decode('["drive_settings", {"speed_mps": 0.2, "turn_rad_s": 0.7}]', LIMITS))
    src.submit("posture", {"height_m": 0.1, "roll": 0.05, "pitch": 0.0})
    src.submit("pattern", {"name": "ripple"})
    assert src.settings == {"speed_mps": 0.2, "turn_rad_s": 0.7, "pattern": "ripple", "height_m": 0.1, "roll": 0.05, "pitch": 0.0}


def test_every_stop_the_driving_person_did_not_ask_for_is_announced_with_why_and_who():
    src, clock = panel()
    src.submit("walk", {"vx": 0.1, "vy": 0.0, "wz": 0.0})
    assert src.walking and src.stopped["seq"] == 0
    clock.t += WATCHDOG_S + 0.01
    assert src.command(0.0) == Stop() and not src.walking
    assert (src.stopped["seq"], src.stopped["why"]) == (1, "watchdog")
    src.submit("walk", {"vx": 0.1, "vy": 0.0, "wz": 0.0})
    src.controller_gone("take_over", 3)
    assert (src.stopped["seq"], src.stopped["why"], src.stopped["by"]) == (2, "take_over", 3)
    src.controller_gone("closed", 3)  # standing already: nothing stopped, nothing announced
    assert src.stopped["seq"] == 2
    src.heard()
    src.submit("walk", {"vx": 0.1, "vy": 0.0, "wz": 0.0})
    src.stop_from_watcher(4)  # any page's STOP stops the robot
    assert src.command(0.0) == Stop() and (src.stopped["seq"], src.stopped["why"], src.stopped["by"]) == (3, "watcher", 4)
    src.submit("stop", {})  # the driving person's own stop is not announced
    assert src.stopped["seq"] == 3


def _snap(t, pose, status=None):
    from spider.runtime.stream import Snapshot

    return Snapshot(t=t, tick=int(t * 50), command=Stop(), source="", q=np.zeros((8, 3)), phases=np.zeros(8), powered=True,
                    pose=np.asarray(pose, dtype=float), odom=np.zeros(3), status=status or {})


def test_run_history_keeps_the_trail_splits_it_at_a_jump_and_counts_lidar_refusals_until_one_is_accepted():
    from spider.station.history import JUMP_M, TRAIL_STEP_M, RunHistory

    h = RunHistory()
    t = 0.0
    for i in range(101):  # 1 m along x at 5 mm a tick
        t += 0.02
        h.publish(_snap(t, [0.005 * i, 0.0, 0.0], {"loop_closures": 1 if i > 50 else 0}))
    h.publish(_snap(t + 0.02, [3.0, 2.0, 0.0], {"loop_closures": 1}))  # a set pose: a jump, not a path
    h.publish(_snap(t + 0.04, [3.0, 2.0 + TRAIL_STEP_M, 0.0], {"loop_closures": 1}))
    v = h.view()
    assert len(v["trail"]) == 2 and v["jumps"] == 1 and v["jump_m"] == JUMP_M
    first = np.array(v["trail"][0])
    assert first[0].tolist() == [0.0, 0.0] and abs(first[-1, 0] - 0.5) < TRAIL_STEP_M and len(first) == 26  # every 2 cm
    assert v["trail"][1] == [[3.0, 2.0], [3.0, 2.02]]
    assert v["closures"] == [[0.255, 0.0]]  # where the robot was when SLAM closed the loop
    # the loop formats each refusal anew (an f-string): equal text, a new object
    refusal_a, refusal_b, mode = "".join(["LidarMode(12 Hz)", ": refused"]), "".join(["LidarMode(12 Hz)", ": refused"]), object()
    for status in ({"refused": refusal_a}, {"refused": refusal_a}, {"refused": refusal_b}):  # a new refusal is a new object
        h.publish(_snap(9.0, [3.0, 2.02, 0.0], status))
    assert h.lidar_view() == {"requests": 2, "refusals": 2, "last": "refused", "refused": refusal_b}
    h.publish(_snap(9.02, [3.0, 2.02, 0.0], {"refused": refusal_b, "lidar_mode": mode}))  # a later request accepted
    h.publish(_snap(9.04, [3.0, 2.02, 0.0], {"refused": refusal_b, "lidar_mode": mode}))
    assert h.lidar_view() == {"requests": 3, "refusals": 2, "last": "accepted", "refused": None}


@pytest.mark.parametrize("raw, kind", [
    ('["leg_lost", {"leg": 8, "lost": true}]', "out_of_range"), ('["leg_lost", {"leg": 1, "lost": 1}]', "wrong_type"),
    ('["leg_lost", {"leg": 1}]', "missing_field"), ('["ack_alarm", {"t_s": 3.2, "kind": "fire"}]', "out_of_range"),
    ('["ack_alarm", {"t_s": NaN, "kind": "damage"}]', "not_finite"), ('["ack_alarm", {"kind": "damage"}]', "missing_field"),
])
def test_bad_lost_leg_and_acknowledge_messages_are_rejected(raw, kind):
    with pytest.raises(protocol.Rejected) as exc:
        protocol.decode(raw, LIMITS)
    assert exc.value.kind == kind


def test_marking_legs_lost_gives_the_gait_leg_lost_once_a_fourth_is_refused_and_a_lost_leg_takes_no_single_leg_command():
    from spider.runtime.vocabulary import LegLost, LegRestored

    src, _ = panel()
    src.submit("leg_foot", {"leg": 1, "xyz": tuple(foot_positions(DESC.geometry(), neutral_joints(DESC))[1])})
    assert isinstance(src.command(0.0), LegFoot)
    r = src.submit("leg_lost", {"leg": 1, "lost": True})
    assert r == {"leg": 1, "lost": True, "lost_legs": [1], "refused": None}
    assert src.command(0.0) == LegLost(1)  # once, then the single-leg hold is gone: the gait leaves single-leg mode for it
    assert isinstance(src.command(0.0), Stop)
    refused = src.submit("leg_joints", {"leg": 1, "q": (0.0, 0.0, 0.0)})
    assert refused == {"leg": 1, "refused": "L2 is lost (folded): restore it first"} and isinstance(src.command(0.0), Stop)
    for leg in (2, 5):
        assert src.submit("leg_lost", {"leg": leg, "lost": True})["refused"] is None
    fourth = src.submit("leg_lost", {"leg": 6, "lost": True})
    assert fourth["refused"] == "L2 L3 R2 are lost already: at most 3 legs can be (a stable gait needs 5)" and src.lost == {1, 2, 5}
    assert [src.command(0.0) for _ in range(2)] == [LegLost(2), LegLost(5)]
    assert src.submit("leg_lost", {"leg": 1, "lost": False})["lost_legs"] == [2, 5] and src.command(0.0) == LegRestored(1)
    src.gait_lost = lambda: (1,)  # restored but not yet put down by the gait: still no single-leg command for it
    assert src.submit("leg_foot", {"leg": 1, "xyz": (0.2, 0.1, -0.1)})["refused"].startswith("L2 is lost")


def test_an_acknowledged_alarm_is_kept_by_the_panel_and_the_twin_status_goes_out_with_the_diagnosis_cut_to_three():
    from spider.station import views

    src, _ = panel()
    kind, p = protocol.decode('["ack_alarm", {"t_s": 12.5, "kind": "damage"}]', LIMITS)
    assert src.submit(kind, p) is None and src.acknowledged == {"t_s": 12.5, "kind": "damage"}
    ranked = [{"fault": f"L{i % 4 + 1}.femur limp", "p": 1.0 / 64} for i in range(64)]
    out = views.twin({"alarm": {"t_s": 12.5, "kind": "damage", "detail": "x"}, "diagnosis": {"t_s": 12.5, "ranked": ranked},
                      "residual": {"translation_m": np.float64("nan")}, "leg": "L1"})
    assert len(out["diagnosis"]["ranked"]) == 3 and out["residual"]["translation_m"] is None and out["leg"] == "L1"
    assert views.twin_hello(None) is None


def test_the_twin_latch_keeps_the_last_alarm_after_the_twin_clears_it_and_takes_a_new_one():
    from types import SimpleNamespace

    from spider.station.twin_latch import TwinLatch

    latch = TwinLatch()
    seen = lambda alarm: latch.publish(SimpleNamespace(twin={"alarm": alarm}))  # noqa: E731
    latch.publish(SimpleNamespace(twin=None))
    assert latch.view() is None
    first = {"t_s": 5.6, "kind": "damage", "detail": "unexplained turn"}
    seen(first)
    assert latch.view() == {"alarm": first, "active": True}
    seen(None)  # the twin cleared it: still latched, no longer in force
    assert latch.view() == {"alarm": first, "active": False}
    seen(dict(first, t_s=12.6, kind="collision"))
    assert latch.view()["alarm"]["kind"] == "collision" and latch.view()["active"] and latch.raised == 2
