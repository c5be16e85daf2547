"""Goals on a map still being made: planned through unknown space, replanned as the map grows, and always
ending (reached, or failed with a reason); a command file's next line takes over a goto still under way;
the summary line and the exit code say what happened; ``path_m`` is the distance walked.

The three goals of the README and issue 24, through `spider run` itself (sim, live SLAM, no --nav-map).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from nav.costmap import Costmap, CostmapConfig
from nav.planner import PlannerConfig, coarse_costmap, plan
from spider.cli.main import main


def _run(tmp_path, capsys, *argv: str) -> tuple[int, dict, str]:
    out = tmp_path / "run"
    rc = main(["run", *argv, "--out", str(out), "--quiet"])
    return rc, json.loads((out / "metrics.json").read_text()), capsys.readouterr().out


def test_a_goal_behind_the_wall_in_unknown_space_is_reached_and_path_m_is_the_distance_walked(tmp_path, capsys):
    # room: the spawn (1.5, 2.0) cannot see behind the L-shaped wall; (8.5, 2.5) is free space there
    rc, m, out = _run(tmp_path, capsys, "--world", "room", "--goal", "8.5,2.5", "--duration", "120")
    g = m["goals"][0]
    assert rc == 0 and g["status"] == "succeeded" and m["goals_reached"] == 1 and m["collisions"] == 0
    assert math.hypot(g["end"][0] - 8.5, g["end"][1] - 2.5) < 0.25
    assert m["sim_s"] < 100.0  # ended by itself at the goal
    assert g["path_m"] == pytest.approx(m["distance_m"], rel=0.02, abs=0.02)  # walked, not the estimate's jitter
    assert "goals: 1 reached" in out


def test_a_goal_inside_the_pillar_fails_as_in_an_obstacle_soon_with_exit_code_3(tmp_path, capsys):
    rc, m, out = _run(tmp_path, capsys, "--world", "room", "--goal", "5.5,4.0", "--duration", "120")
    g = m["goals"][0]
    assert rc == 3 and g["status"] == "failed" and g["reason"].startswith("goal_in_obstacle")
    assert m["sim_s"] < 30.0  # a few failed plans on the growing map, then the run ends by itself
    assert g["path_m"] == pytest.approx(m["distance_m"], abs=0.01) and g["path_m"] < 0.05  # it stood still
    assert "goals: 0 reached, 1 failed: (5.50, 4.00) goal_in_obstacle" in out


def test_the_readme_office_goal_beyond_the_first_map_is_walked_towards_not_outside_map(tmp_path, capsys):
    rc, m, out = _run(tmp_path, capsys, "--world", "office", "--goal", "14.5,7.5", "--duration", "25")
    g = m["goals"][0]
    assert g["status"] == "active" and "outside_map" not in g["reason"]  # still on its way when --duration ended
    assert m["nav_counters"]["plan_failures"] == 0
    spawn = json.loads((tmp_path / "run" / "config.json").read_text())["spawn"]
    truth = np.loadtxt(tmp_path / "run" / "ground_truth.tum")
    start, end = math.hypot(14.5 - spawn[0], 7.5 - spawn[1]), math.hypot(14.5 - truth[-1, 1], 7.5 - truth[-1, 2])
    assert start - end > 3.0  # it walked towards the goal
    assert rc == 3 and "1 not finished: (14.50, 7.50) the run ended first" in out  # not reached: exit code 3


def test_a_stuck_goto_does_not_block_the_command_file_the_next_line_takes_over_and_the_run_ends(tmp_path, capsys):
    commands = tmp_path / "stuck.txt"
    commands.write_text("0 power_on\n0.5 goto 5.5 4.0\n3 forward 0.15\n9 stop\n")  # the pillar's inside: no way there
    rc, m, _ = _run(tmp_path, capsys, "--world", "room", "--commands", str(commands))
    g = m["goals"][0]
    assert rc == 0 and g["status"] == "canceled" and g["reason"] == "superseded by the next command line"
    assert m["sim_s"] < 12.0  # the run ended after its last line (no --duration)
    truth = np.loadtxt(tmp_path / "run" / "ground_truth.tum")
    assert truth[-1, 1] - 1.5 > 0.5  # the forward line walked it east from the spawn (1.5, 2.0)


# ---- the planner on unknown space ---------------------------------------------------------------------------------
def _corridor_with_unknown() -> Costmap:
    """6 x 3 m at 5 cm: a wall along y = 1.5 from x = 2 to 4 (known), everything north of y = 1.5 unknown."""
    data = np.zeros((60, 120), np.int8)
    data[30:, :] = -1
    data[29:31, 40:80] = 100
    cm = Costmap(CostmapConfig(robot_radius_m=0.3, inflation_radius_m=0.6))
    cm.update_map(data, 0.05, (0.0, 0.0))
    return cm


def test_a_path_through_unknown_space_keeps_the_robots_radius_from_known_walls():
    cm = _corridor_with_unknown()
    res = plan(cm, (1.0, 1.65), (5.0, 1.65), PlannerConfig(allow_unknown=True))  # the straight line skims the wall's top
    assert res.ok and res.clearance_m.min() > 0.3  # it goes round: never within the robot's radius of the wall
    # without allow_unknown the goal is refused with its reason
    assert plan(cm, (1.0, 0.7), (5.0, 2.5), PlannerConfig()).reason == "goal_in_unknown"
    # an unknown goal within the robot's radius of a known wall is in the obstacle
    assert plan(cm, (1.0, 2.5), (3.0, 1.7), PlannerConfig(allow_unknown=True)).reason == "goal_in_obstacle"


def test_the_coarse_grid_keeps_a_wall_with_unknown_space_on_both_sides_a_wall():
    data = np.full((40, 40), -1, np.int8)  # unknown but for a strip of free space in the west
    data[:, :8] = 0
    data[:, 20] = 100  # a one-cell wall with unknown space on both sides (seen edge-on)
    cm = Costmap(CostmapConfig(robot_radius_m=0.1, inflation_radius_m=0.2))
    cm.update_map(data, 0.05, (0.0, 0.0))
    coarse = coarse_costmap(cm, 2)
    assert (coarse.cost[:, 10] >= 253).all()  # the pooled wall column (cells 20, 21: lethal + unknown) stays a wall
    res = plan(cm, (0.5, 1.0), (1.8, 1.0), PlannerConfig(allow_unknown=True, downsampling_factor=2))
    assert not res.ok and res.reason == "unreachable"


# ---- the navigator's bounds, fed the loop's snapshots directly ---------------------------------------------------
def _room_map():
    """A 6 x 4 m room at 5 cm, walls on its border, all of it seen free."""
    from slam.map_io import GridMap

    data = np.zeros((80, 120), np.int8)
    data[:2, :] = data[-2:, :] = data[:, :2] = data[:, -2:] = 100
    return GridMap(data, 0.05, (0.0, 0.0, 0.0))


def _drive(nav, poses, grid, dt: float = 0.02, map_seq: int = 1):
    """Publish one Snapshot per pose (the robot at that pose, the map ``grid``) and ask for the tick's command."""
    from spider.runtime.stream import Snapshot
    from spider.runtime.vocabulary import Stop

    for i, pose in enumerate(poses):
        t = i * dt
        snap = Snapshot(t=t, tick=i, command=Stop(), source="test", q=np.zeros((8, 3)), phases=np.zeros(8), powered=True,
                        pose=np.asarray(pose, float), odom=np.asarray(pose, float), map=grid, map_seq=map_seq)
        nav.publish(snap)
        nav.command(t)
        if not nav.active:
            return t
    return None


def _navigator(**kw):
    from spider.navigation.navigator import NavConfig, Navigator
    from spider.robot.description import load_description

    cfg = NavConfig.for_robot(load_description())
    for k, v in kw.items():
        setattr(cfg, k, v)
    return Navigator(cfg, threaded=False)


def test_a_goal_that_makes_no_progress_fails_after_the_timeout_with_that_reason():
    from spider.runtime.vocabulary import Goal

    nav = _navigator(no_progress_timeout_s=6.0)
    nav.handle(Goal(5.0, 2.0))
    t_end = _drive(nav, [(1.0, 2.0, 0.0)] * 600, _room_map())  # held where it is (its feet slip): 12 s
    assert t_end is not None and 6.0 < t_end < 7.0
    assert nav.goals[-1]["status"] == "failed" and nav.goals[-1]["reason"].startswith("no_progress")
    assert nav.status_dict()["goal_status"] == "failed" and nav.status_dict()["goal_reason"].startswith("no_progress")
    # walking towards it is progress: the same timeout does not end it
    nav.handle(Goal(5.0, 2.0))
    assert _drive(nav, [(1.0 + 0.2 * 0.02 * i, 2.0, 0.0) for i in range(500)], _room_map()) is None
    assert nav.active and nav.status_dict()["goal_status"] == "active"


def test_a_goal_beyond_the_live_map_is_planned_through_unknown_space_unless_it_is_far_beyond():
    from spider.runtime.vocabulary import Goal

    nav = _navigator()
    nav.handle(Goal(9.0, 2.0))  # 3 m east of the room's east wall: no door there yet, but the map may grow
    _drive(nav, [(1.0, 2.0, 0.0)] * 5, _room_map())
    assert nav.active and nav.reason.startswith("unreachable")  # walled in on this map: not failed at once
    _drive(nav, [(1.0, 2.0, 0.0)] * 500, _room_map())
    assert nav.goals[-1]["status"] == "failed" and nav.goals[-1]["reason"].startswith("unreachable")  # the map never opened
    door = _room_map()
    door.data[30:50, -2:] = 0  # a 1 m door in the east wall
    nav.handle(Goal(9.0, 2.0))
    _drive(nav, [(1.0, 2.0, 0.0)] * 5, door, map_seq=2)
    assert nav.state == "following" and nav._plan.path[-1] == pytest.approx([9.0, 2.0])
    assert nav.costmap.shape[1] * nav.costmap.resolution >= 9.0 + nav.cfg.goal_frame_margin_m - 0.05  # the grid grew
    nav.handle(Goal(60.0, 2.0))  # 54 m beyond the map: refused at once
    _drive(nav, [(1.0, 2.0, 0.0)] * 5, door, map_seq=2)
    assert nav.goals[-1]["status"] == "failed" and nav.goals[-1]["reason"].startswith("outside_map")
