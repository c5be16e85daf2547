"""The command stack's rule: person > navigator (while active) > script > Stop; a person's Stop cancels
navigation; Goal/Explore go to the navigator, the other loop commands come out for the loop, and the
loop acts on them (mapping flag, lidar mode, the estimator's handle)."""

from __future__ import annotations

import numpy as np

from spider.runtime.command_file import parse_commands
from spider.runtime.command_source import CommandStack, KeyboardSource, ScriptedKeys, ScriptSource
from spider.robot.description import load_description
from spider.errors import ConfigError
from spider.robot.hal import LidarScan
from spider.runtime.loop import ControlLoop, LoopConfig
from spider.runtime.stream import StateStream
from spider_eval.slot import PosesOnly
from spider.runtime.vocabulary import CancelGoal, Explore, Goal, LidarMode, SetMapping, SetPose, Stop, Walk


class Planner:
    """A navigator: active between a Goal and its CancelGoal, walking forward meanwhile."""

    def __init__(self) -> None:
        self.active = False
        self.handled: list = []

    def handle(self, command) -> None:
        self.handled.append(command)
        self.active = isinstance(command, (Goal, Explore))

    def command(self, t: float):
        return Walk(vx=0.2)


class Person:
    """A person source holding a scripted command per time (None: no opinion)."""

    name = "person"
    done = False

    def __init__(self, plan: list[tuple[float, object]]) -> None:
        self.plan = plan

    def command(self, t: float):
        held = None
        for t0, c in self.plan:
            if t >= t0:
                held = c
        return held


def test_nobody_gives_stop_and_a_script_drives_when_alone():
    assert CommandStack().command(0.0) == Stop()
    stack = CommandStack([ScriptSource(parse_commands("0 forward 0.1\n5 stop\n"))])
    assert stack.command(1.0) == Walk(vx=0.1) and stack.source_name == "<commands>"


def test_navigator_beats_the_script_while_active_and_a_script_goal_reaches_it_once():
    nav = Planner()
    script = ScriptSource(parse_commands("0 forward 0.1\n2 goto 1.5 -0.5 1.57\n4 rotate_left 0.3\n"))
    stack = CommandStack([script], navigator=nav)
    assert stack.command(1.0) == Walk(vx=0.1)  # navigator idle: the script drives
    assert stack.command(2.0) == Walk(vx=0.2) and stack.source_name == "navigator"
    assert stack.command(3.0) == Walk(vx=0.2)  # the goal line is an event once, not per tick
    assert nav.handled == [Goal(1.5, -0.5, 1.57)]
    assert stack.command(3.9) == Walk(vx=0.2)
    assert stack.command(4.0) == Walk(wz=0.3) and stack.source_name == "<commands>"  # the next line takes over at its time
    assert nav.handled == [Goal(1.5, -0.5, 1.57), CancelGoal()] and not nav.active  # ... and cancels the goal it superseded
    assert stack.pop_events() == []  # Goal went to the navigator, not to the loop


def test_a_persons_stop_beats_navigator_and_script_and_cancels_the_goal():
    nav = Planner()
    script = ScriptSource(parse_commands("0 forward 0.1\n1 explore\n"))
    person = Person([(3.0, Stop()), (5.0, None)])
    stack = CommandStack([script], persons=[person], navigator=nav)
    assert stack.command(2.0) == Walk(vx=0.2)  # exploring
    assert stack.command(3.0) == Stop() and stack.source_name == "person"
    assert nav.handled == [Explore(), CancelGoal()] and not nav.active  # the person's Stop cancelled it
    assert stack.command(4.0) == Stop()
    assert stack.command(5.0) == Stop()  # person has no opinion again, nor has the navigator; the script holds explore
    assert stack.source_name == "none"


def test_without_a_navigator_a_goal_is_a_loop_event_and_person_events_come_out_too():
    script = ScriptSource(parse_commands("0 goto 1 2\n1 forward 0.1\n"))
    keys = KeyboardSource(ScriptedKeys([(0.5, "R")]))
    stack = CommandStack([script], persons=[keys])
    assert stack.command(0.0) == Stop()  # the goal line gives no gait command
    assert stack.pop_events() == [Goal(1.0, 2.0, None)]
    assert stack.command(0.5) == Stop() and stack.source_name == "keys"  # the key made the person take over
    assert stack.pop_events() == [SetMapping(False)] and stack.pop_events() == []


# ---- the loop acts on the events ------------------------------------------------------------------
class PaperRobot:
    """A backend without physics: its clock advances by sleep_until; a square room's scan every 0.2 s; records calls."""

    def __init__(self) -> None:
        self.description = load_description()
        self.t, self.next_scan = 0.0, 0.1
        self.lidar_modes: list = []
        self.power: list[bool] = []

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        self.t = max(self.t, t)

    def set_servo_power(self, on: bool) -> None:
        self.power.append(on)

    def command_joints(self, q) -> None:
        assert np.shape(q) == (8, 3)

    def scans(self) -> list[LidarScan]:
        out = []
        while self.t >= self.next_scan:
            a = np.linspace(-np.pi, np.pi, 360, endpoint=False)
            r = 2.0 / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a)))
            out.append(LidarScan(self.next_scan, a, r, np.zeros(360), np.full(360, 40, np.uint8)))
            self.next_scan += 0.2
        return out

    def set_lidar_mode(self, rate_hz, sector):
        if rate_hz is not None and not 2.0 <= rate_hz <= 10.0:
            raise ConfigError(f"lidar rate {rate_hz} Hz outside 2-10 Hz")
        self.lidar_modes.append((rate_hz, sector))
        return (rate_hz, sector)

    def lidar_mode(self):
        return self.lidar_modes[-1] if self.lidar_modes else None  # LidarModeControl: both methods

    def close(self) -> None:
        pass


class Localiser(PosesOnly):
    """An estimator that counts scans and takes SetPose (the localisation slot)."""

    latest = None

    def __init__(self) -> None:
        self.submitted, self.handled = [], []

    def submit(self, event) -> None:
        self.submitted.append(event.scan.stamp)

    def handle(self, command) -> None:
        self.handled.append(command)


class Events:
    """A person source that only gives loop commands, at given times."""

    name = "panel"
    done = False

    def __init__(self, plan) -> None:
        self.plan, self._sent = list(plan), 0

    def command(self, t: float):
        self.t = t  # the stack asks for the command first, then for the events
        return None

    def events(self):
        out = []
        while self._sent < len(self.plan) and self.plan[self._sent][0] <= self.t:
            out.append(self.plan[self._sent][1])
            self._sent += 1
        return out


def test_the_loop_routes_mapping_lidar_mode_and_set_pose():
    from gait.engine import GaitEngine

    robot, est = PaperRobot(), Localiser()
    panel = Events([(1.0, SetMapping(False)), (1.0, LidarMode(7.0, (-1.0, 1.0))), (2.0, SetMapping(True)),
                    (2.5, SetPose(1.0, 2.0, 0.5)), (2.6, LidarMode(50.0, None))])
    stack = CommandStack(persons=[panel])
    desc = robot.description
    stream = StateStream()
    last = stream.subscribe(maxlen=1)
    loop = ControlLoop(robot, GaitEngine(desc.geometry(), desc.gait_params()), stack, est, stream, np.zeros(3),
                       LoopConfig(duration_s=3.0))
    rec = loop.run()
    assert robot.power == [True]  # the first tick powers the servos
    assert robot.lidar_modes == [(7.0, (-1.0, 1.0))]
    assert est.handled == [SetPose(1.0, 2.0, 0.5)]
    stamps = np.asarray(est.submitted)
    assert len(rec.scan_stamps) == 15  # the loop saw every scan ...
    assert len(stamps) == 10 and not np.any((stamps > 1.0) & (stamps < 2.0))  # ... the estimator none while not mapping
    assert rec.ignored == [LidarMode(50.0, None)]  # a mode the backend refuses: counted, the run went on
    status = last.drain()[-1].status
    assert status["lidar_mode"] == (7.0, (-1.0, 1.0)) and "outside 2-10 Hz" in status["refused"]
