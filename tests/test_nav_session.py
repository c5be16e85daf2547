"""The navigator in the real loop (spider.session.session): `--goal` flags -> navigator + task -> a run that ends by itself at the goal."""

import argparse
import json
import math

import numpy as np

from spider.session import nav_setup
from spider.session.options import RunOptions
from spider.session.session import build, collect, write


def test_a_goal_run_through_the_session_reaches_the_goal_ends_and_reports_it(tmp_path):
    p = argparse.ArgumentParser()
    nav_setup.add_arguments(p)
    args = p.parse_args(["--goal", "3.6,2.0"])  # the room's spawn is (1.5, 2.0): 2.1 m east, the plant pot to its north
    opts = RunOptions(world="room", duration_s=60.0, out=tmp_path / "run", progress=False, rrd=tmp_path / "run.rrd")
    from spider.robot.description import load_description

    nav, task = nav_setup.make_navigation(args, load_description(), threaded=False)
    session = build(opts, persons=[task], navigator=nav)
    ev = nav_setup.attach_navigation(session, nav)
    sub = session.stream.subscribe(maxlen=100_000)
    record = session.run()
    snaps = sub.drain()
    run_metrics, config = collect(session, record)
    run_metrics.update(nav_setup.navigation_metrics(nav, ev))
    metrics = write(session, record, run_metrics, config, echo=None)
    assert record.sim_s < 59.0  # the task ended the run (done once the navigator finished)
    truth = np.array([s.truth.pose for s in snaps])
    assert math.hypot(truth[-1, 0] - 3.6, truth[-1, 1] - 2.0) < 0.2
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert saved["goals_reached"] == 1 and saved["goals_failed"] == 0 and saved["collisions"] == 0
    g = saved["goals"][0]
    assert g["status"] == "succeeded" and 2.0 < g["path_m"] < 2.6 and g["time_s"] > 5
    assert metrics["min_clearance_m"] > 0
    assert any(s.nav and s.nav.get("plan") is not None for s in snaps)  # the plan rides in Snapshot.nav
    assert b"world/nav/plan" in (tmp_path / "run.rrd").read_bytes()


def test_spider_run_walks_the_goto_line_of_a_command_file_and_ends_when_the_navigator_is_done(tmp_path):
    from spider.cli.main import main

    commands = tmp_path / "goto.txt"
    commands.write_text("0 power_on\n0.5 goto 3.6 2.0\n")
    assert main(["run", "--commands", str(commands), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert saved["goals_reached"] == 1 and saved["goals_failed"] == 0 and saved["collisions"] == 0
    assert 5.0 < saved["sim_s"] < 40.0  # ended by itself once the goal was reached (no --duration given)
    end = saved["goals"][0]["end"]
    assert math.hypot(end[0] - 3.6, end[1] - 2.0) < 0.2


def test_spider_run_goal_flag_rejects_a_malformed_goal_before_the_robot_starts(tmp_path, capsys):
    from spider.cli.main import main

    assert main(["run", "--goal", "3.6", "--out", str(tmp_path / "run"), "--quiet"]) == 2
    assert "--goal must be X,Y" in capsys.readouterr().err and not (tmp_path / "run").exists()
