"""spider/session/session.py: build -> run -> collect -> write with the pieces the next commands drop in
(a navigator fed by a command file's goto, an MCAP recording replayed by `spider slam`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from slam.tum import read_tum
from spider.cli.main import main
from spider.session.options import RunOptions
from spider.errors import ConfigError
from spider.session.session import build, collect, write
from spider.runtime.vocabulary import CancelGoal, Goal, Walk


class StraightLine:
    """A navigator that walks forward at 0.1 m/s until its goal's x is reached (ground truth via the snapshot)."""

    def __init__(self) -> None:
        self.active, self.goal, self.handled, self.x = False, None, [], None

    def handle(self, command) -> None:
        self.handled.append(command)
        self.goal = command if isinstance(command, Goal) else None
        self.active = self.goal is not None

    def command(self, t: float):
        if self.x is not None and self.goal is not None and self.x >= self.goal.x:
            self.handle(CancelGoal())
            return None
        return Walk(vx=0.1)

    def status_dict(self) -> dict:
        return {"goal": None if self.goal is None else [self.goal.x, self.goal.y], "active": self.active}

    def publish(self, snap) -> None:  # it also watches the stream (pose estimate)
        self.x = float(snap.pose[0])

    def close(self) -> None:
        pass


def test_a_goto_line_reaches_the_navigator_which_walks_until_the_goal_and_the_outputs_are_written(tmp_path):
    commands = tmp_path / "goto.txt"
    commands.write_text("0 power_on\n1 goto 2.0 2.0\n")  # the room's spawn is (1.5, 2.0) facing +x
    nav = StraightLine()
    session = build(RunOptions(world="room", commands=commands, duration_s=10.0, out=tmp_path / "run", progress=False),
                    navigator=nav)
    session.stream.attach(nav)
    sub = session.stream.subscribe(maxlen=10_000)
    record = session.run()
    snaps = sub.drain()
    run_metrics, config = collect(session, record)
    metrics = write(session, record, run_metrics, config, echo=None)
    assert nav.handled[0] == Goal(2.0, 2.0, None) and isinstance(nav.handled[-1], CancelGoal)
    walked = [s.source for s in snaps]
    assert "navigator" in walked and walked[-1] == "none"  # it drove, then stopped at the goal
    truth = np.array([s.truth.pose for s in snaps])
    assert abs(truth[-1, 0] - 2.05) < 0.10  # the goal's x (0.5 m ahead), within the stopping distance
    assert any(s.nav == {"goal": [2.0, 2.0], "active": True} for s in snaps)
    assert config["navigator"] == "StraightLine" and metrics["scans"] == len(record.scan_stamps) > 40
    assert (tmp_path / "run" / "map.yaml").is_file() and metrics["falls"] == 0


def test_an_mcap_recording_of_a_run_replays_to_the_live_trajectory(tmp_path):
    out, rec = tmp_path / "live", tmp_path / "run.mcap"
    assert main(["run", "--duration", "8", "--out", str(out), "--record", str(rec), "--quiet"]) == 0
    assert main(["slam", str(rec), "--out", str(tmp_path / "replay"), "--quiet"]) == 0
    t_live, live = read_tum(out / "trajectory.tum")
    t_rep, rep = read_tum(tmp_path / "replay" / "trajectory.tum")
    assert len(t_rep) == len(t_live) == json.loads((out / "metrics.json").read_text())["scans"]
    assert np.allclose(t_rep, t_live) and np.abs(rep[:, :2] - live[:, :2]).max() < 1e-3


def test_a_bad_record_suffix_is_refused_before_the_robot_starts(tmp_path):
    with pytest.raises(ConfigError, match=r"--record .*run.bag: unknown recording format '.bag'"):
        build(RunOptions(world="room", duration_s=1.0, out=tmp_path / "o", record=tmp_path / "run.bag", progress=False))


def test_maps_and_debug_grids_are_made_only_for_an_observer_that_shows_them(tmp_path):
    plain = build(RunOptions(world="room", duration_s=1.0, out=tmp_path / "a", progress=False))
    viewed = build(RunOptions(world="room", duration_s=1.0, out=tmp_path / "b", rrd=tmp_path / "b.rrd", progress=False))
    try:
        assert plain.loop.config.map_period_s == float("inf") and plain.loop.config.debug_period_s == float("inf")
        assert viewed.loop.config.map_period_s == 3.0 and viewed.loop.config.debug_period_s == 1.0
    finally:
        plain.robot.close()
        viewed.robot.close()
        viewed.viewer.final(0.0, None, np.zeros((0, 3)), None)
