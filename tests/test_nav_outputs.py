"""What navigation leaves behind: the plan and path in the Rerun recording, Snapshot.nav, `spider eval`'s table and plot."""

import argparse
import csv
import json

import numpy as np
import pytest

from spider.runtime.vocabulary import Goal
from spider.errors import ConfigError
from spider_eval.harness import NavHarness
from spider_sim.worlds.world import World, load_world


def test_plan_and_path_reach_the_rerun_recording_and_the_snapshot(tmp_path):
    rr = pytest.importorskip("rerun")
    from spider.observers.nav_viz import NavRerun

    rr.init("nav_test", spawn=False)
    rr.save(str(tmp_path / "nav.rrd"))
    room = load_world("room")
    h = NavHarness(World("room_mid", room.yaml_path, room.grid, (1.0, 4.0, 0.0)), seed=0, static_map=True)
    h.stream.attach(NavRerun(rr))
    seen = []
    h.stream.attach(type("Spy", (), {"publish": lambda self, s: seen.append(s.nav), "close": lambda self: None})())
    h.at(0.5, lambda hh: hh.nav.handle(Goal(2.5, 4.0)))
    h.run(20.0, until=lambda hh: hh.record.t[-1] > 1.0 and not hh.nav.active)
    h.close()
    rr.disconnect()
    data = (tmp_path / "nav.rrd").read_bytes()
    for entity in (b"world/nav/plan", b"world/nav/path", b"world/nav/goal"):
        assert entity in data
    plans = [s["plan"] for s in seen if s and s.get("plan") is not None]
    assert plans and np.allclose(plans[0][-1], (2.5, 4.0), atol=0.06)
    assert seen[-1]["state"] == "succeeded" and seen[-1]["goals"][-1]["status"] == "succeeded"


def eval_args(tmp_path, **kw):
    from spider.cli import eval as ev

    p = argparse.ArgumentParser()
    ev.add_arguments(p)
    argv = ["--out", str(tmp_path)]
    for k, v in kw.items():
        argv += [f"--{k.replace('_', '-')}"] + ([] if v is True else [str(x) for x in (v if isinstance(v, list) else [v])])
    return p.parse_args(argv)


def test_eval_rejects_unknown_worlds_and_rules_before_starting(tmp_path):
    from spider.cli import eval as ev

    with pytest.raises(ConfigError, match="unknown world 'mars'.*room"):
        ev.validate(eval_args(tmp_path, worlds=["mars"]))
    with pytest.raises(ConfigError, match="explore_lite"):
        ev.validate(eval_args(tmp_path, rules=["random"]))


def test_eval_runs_a_scenario_on_ray_and_writes_the_table_and_plot(tmp_path):
    pytest.importorskip("ray")
    from spider.cli import eval as ev

    args = eval_args(tmp_path, worlds=["room"], goals=1, min_goal_distance_m=1.0, no_explore=True, num_cpus=1)
    assert ev.run(args) == 0
    rows = list(csv.DictReader((tmp_path / "goals.csv").open()))
    assert len(rows) == 1 and rows[0]["world"] == "room"
    assert rows[0]["success"] == "True" and int(rows[0]["collisions"]) == 0
    assert float(rows[0]["path_ratio"]) < 1.3 and float(rows[0]["shortest_m"]) >= 1.0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["goals"] == 1 and s["success_rate"] == 1.0
    assert (tmp_path / "eval.png").stat().st_size > 10_000


def test_eval_explore_table_says_how_each_exploration_ended(tmp_path):
    """explore.csv carries the exploration's end (by the explorer or the limit, why, when) and the walk
    home beside the coverage: a researcher compares rules from the table, not from metrics.json files."""
    pytest.importorskip("ray")
    from spider.cli import eval as ev

    args = eval_args(tmp_path, no_goto=True, explore_worlds=["room"], rules=["gain"], explore_limit_s=20, num_cpus=1)
    assert ev.run(args) == 0
    rows = list(csv.DictReader((tmp_path / "explore.csv").open()))
    assert len(rows) == 1 and rows[0]["rule"] == "gain" and rows[0]["limit_s"] == "20.0"
    row = rows[0]
    assert 0.2 < float(row["coverage_at_limit"]) <= 1.0 and float(row["walked_at_limit_m"]) > 0.3
    if row["ended"] == "running":  # 20 s is too short to map the room: the run stopped it
        assert "still exploring" in row["end_reason"] and row["exploration_done_s"] == "" and row["returned_home"] == "False"
    else:
        assert row["ended"] == "no_frontier" and float(row["exploration_done_s"]) <= 21.0, row
    with pytest.raises(ConfigError, match="--finish-s"):
        ev.validate(eval_args(tmp_path, finish_s=-1))
