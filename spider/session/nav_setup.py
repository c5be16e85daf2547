"""The navigation flags of `spider run` and what they build: a navigator, its task, its observers.

``add_arguments(parser)`` adds ``--goal X,Y[,YAW]``, ``--explore``, ``--explore-rule`` and
``--nav-map``; ``make_navigation(args, description, threaded)`` returns ``(navigator, task)`` (both
None without a goal or exploration; a navigator alone when only command-file ``goto``/``explore``
lines will use it). The run passes ``navigator=`` and ``persons=[task]`` to ``session.build``,
then ``attach_navigation(session, navigator)`` (stream observers, maps for the costmap, Rerun
entities and, in the sim, the evaluation), and after the run ``navigation_metrics(...)`` for
metrics.json. Bad flags raise ConfigError before the robot starts.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from spider.errors import ConfigError

if TYPE_CHECKING:  # heavy at import (numba kernels): the CLI imports this module for its flags only
    from spider.navigation.navigator import Navigator
    from spider.observers.nav_evaluation import NavEvaluation
    from spider.session.session import Session


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--goal", default=None, metavar="X,Y[,YAW]",
                        help="walk to (X, Y) [m] in the world frame (ending at YAW [rad]), then end the run; exit code 3 "
                             "when it was not reached (failed, or --duration ran out), the summary says why")
    parser.add_argument("--explore", action="store_true", help="explore the unknown world until no frontier is left, return to the start, end")
    parser.add_argument("--explore-rule", default="gain", help="frontier rule: gain (ours, default) or explore_lite (the baseline)")
    parser.add_argument("--nav-map", type=Path, default=None, help="plan on this saved map (map YAML) instead of the live SLAM map")


def make_navigation(args: argparse.Namespace, description: Any, threaded: bool, commands_use_nav: bool = False) -> tuple[Any, Any]:
    """(navigator, task) for the flags; (None, None) when nothing asks for navigation."""
    from dataclasses import replace

    from nav.explorer import RULES
    from spider.navigation.navigator import NavConfig, Navigator, NavTask, parse_goal_arg
    from spider.runtime.vocabulary import Explore

    goal = parse_goal_arg(args.goal) if getattr(args, "goal", None) else None
    explore = bool(getattr(args, "explore", False))
    if goal is not None and explore:
        raise ConfigError("give either --goal or --explore, not both")
    rule = getattr(args, "explore_rule", "gain")
    if rule not in RULES:
        raise ConfigError(f"unknown --explore-rule '{rule}'; choose one of {', '.join(RULES)}")
    static = None
    if getattr(args, "nav_map", None) is not None:
        from slam.map_io import MapFormatError, read_map

        try:
            static = read_map(args.nav_map)
        except MapFormatError as exc:
            raise ConfigError(f"--nav-map: {exc}") from exc
    if goal is None and not explore and not commands_use_nav:
        return None, None
    cfg = NavConfig.for_robot(description)
    cfg.explorer = replace(cfg.explorer, rule=rule)
    params = description.gait_params()
    nav = Navigator(cfg, params.max_speed_mps, params.max_yaw_rate_rad_s, static_map=static, threaded=threaded)
    task = None if goal is None and not explore else NavTask(nav, goal if goal is not None else Explore())
    return nav, task


def attach_navigation(session: Session, navigator: Navigator, map_period_s: float = 2.0) -> NavEvaluation | None:
    """Observers for a session with a navigator; returns the sim evaluation (None on a real robot)."""
    navigator.attach(session.stream)
    if navigator.static_map is None:
        session.want_maps(map_period_s=map_period_s)  # the costmap's static layer is the live SLAM map
    viewer = session.viewer
    if getattr(viewer, "rr", None) is not None:
        from spider.observers.nav_viz import NavRerun

        session.stream.attach(NavRerun(viewer.rr))
    truth = session.loop.truth
    if session.world is not None and truth is not None:
        from spider.observers.nav_evaluation import NavEvaluation

        ev = NavEvaluation(truth, session.world, session.robot.description)
        session.stream.attach(ev)
        return ev
    return None


GOAL_NOT_REACHED = 3  # `spider run --goal`'s exit code when its goal was not reached


def exit_code(navigator: Any, task: Any, run_metrics: dict) -> int:
    """`spider run`'s exit code: ``GOAL_NOT_REACHED`` (3) when ``--goal``'s goal failed, was canceled or was still
    under way when the run ended (the summary line says why); else 0. An interrupted run keeps 0 (its outputs
    say so)."""
    from spider.runtime.vocabulary import Goal

    if navigator is None or task is None or not isinstance(getattr(task, "task", None), Goal) or run_metrics.get("interrupted"):
        return 0
    goals = [g for g in navigator.goals if g.get("kind") == "goal"]
    return 0 if goals and goals[-1]["status"] == "succeeded" else GOAL_NOT_REACHED


def navigation_metrics(navigator: Any, evaluation: Any = None) -> dict:
    """metrics.json's navigation part: goals (reached / failed, reasons, time, path length) + sim measures."""
    from spider.navigation.navigator import navigator_metrics

    out = navigator_metrics(navigator)
    if evaluation is not None:
        out.update(evaluation.metrics())
    return out
