"""`spider station`: the control panel in the browser, served beside the loop (paced by the wall clock)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

HELP = "the control panel in a browser: drive, servo power, legs, lidar, map, SLAM views (serves a web page)"
EXAMPLES = """examples:
  spider station                                   # the twin in the default world; open the printed URL
  spider station --world office --bind 127.0.0.1:8080
  spider station --backend udp://ROBOT:7770        # the robot over the link (spider serve on the Pi)
  spider station --bind 0.0.0.0:8080               # reachable from other machines (prints a warning)
  spider station --description damaged.yaml --repertoire runs/repertoire   # the "adapt" button on a damaged twin
  spider station --shadow --description limp.yaml  # the shadow twin's residual, alarm and diagnosis on a faulty twin

The URL carries an access token (as Jupyter): the first visit turns it into a cookie; without it
every page and socket is refused. One browser drives at a time; others watch until they press
"take control". Ctrl-C, SIGTERM or SIGHUP ends the run and writes the usual outputs (map, trajectories,
metrics.json saying which signal); the exit code is then 128 + the signal's number.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from spider.cli.inputs import BACKEND, OUTPUT_DIR, WORLD, host_port

    parser.add_argument("--backend", type=BACKEND, default="sim", help="sim, real or udp://HOST:PORT (default: sim)")
    parser.add_argument("--world", type=WORLD, default=None, help="sim world: built-in name or a map YAML (default: room)")
    parser.add_argument("--seed", type=int, default=0, help="sim seed (default 0)")
    parser.add_argument("--bind", type=host_port("127.0.0.1"), default=("127.0.0.1", 8080), help="HOST:PORT of the web page (default 127.0.0.1:8080; port 0: any free)")
    parser.add_argument("--key", default=None, help="link key file for udp:// (default ~/.config/spider/link.key)")
    parser.add_argument("--out", type=OUTPUT_DIR, default=None, help="output folder (default: ./runs/<timestamp>/)")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds (default: until Ctrl-C)")
    parser.add_argument("--description", type=Path, default=None, help="robot description YAML for sim and real, faults too in the sim (default models/spider.yaml)")
    parser.add_argument("--repertoire", type=Path, default=None,
                        help="gait repertoire for the \"adapt\" button: a `spider repertoire` folder (default as `spider adapt`: "
                             "runs/repertoire if it is there, else data/repertoire; without one the button is disabled)")
    parser.add_argument("--adapt-budget-s", type=float, default=120.0, help="robot time an adaptation may take [s] (default 120)")
    from spider.cli.localize import add_map_arguments
    from spider.cli.run import add_shadow_arguments

    add_shadow_arguments(parser)  # --shadow / --no-shadow, --shadow-description, --adapt
    add_map_arguments(parser)  # --map MAP.yaml [--initial-pose X,Y,YAW | --global]: localise instead of mapping


def build(backend: str = "sim", world: str | None = None, seed: int = 0, key: str | None = None, out: Path | None = None,
          map_args: argparse.Namespace | None = None, shadow: bool | None = None, shadow_description: Path | None = None,
          description: Path | None = None, repertoire: Path | None = None, adapt: Any = None,
          take_offers: bool = False) -> Any:
    """(session, station): the run (spider.session.session: robot, stack with the panel as its person, state
    stream, loop paced by the wall clock with SLAM beside it) and the panel's server side.
    The loop ends when ``station.panel.done`` is set (``--duration``) or on Ctrl-C. ``repertoire`` (None: the default
    folder, if it is there) feeds the "adapt" button; ``adapt``: its spider.station.adapt_runner.AdaptConfig.
    ``take_offers`` (--adapt): the loop takes the shadow twin's offers ("walk without L3") on its own."""
    from spider.session import session as sessions
    from spider.session.options import RunOptions
    from spider.station.panel_source import PanelSource
    from spider.station.server import Station, limits_for
    from spider.session.realtime import prepare_wall_clock_process, warm_up_slam

    from spider.session import nav_setup
    from spider.robot.description import load_description
    from spider.navigation.navigator import NavConfig, Navigator

    candidates, unavailable = load_repertoire(repertoire)  # a bad --repertoire fails here, before anything opens
    warm_up_slam()  # numba compiles (or loads) the matcher now, not in the first seconds of the loop
    panel = PanelSource(None)
    opts = RunOptions(backend=backend, world=world, seed=seed, out=out, key=key, realtime=True, progress=False,
                      shadow=shadow, shadow_description=shadow_description, description=description, adapt=take_offers)
    desc0 = load_description(description)
    params = desc0.gait_params()
    # a map click is a Goal: the navigator plans beside the loop (its own thread), the panel's Stop cancels it
    nav = Navigator(NavConfig.for_robot(desc0), params.max_speed_mps, params.max_yaw_rate_rad_s, threaded=True)
    estimator = None
    if map_args is not None:  # the panel's "set pose" drag and "global localisation" button drive it
        from spider.cli.run import localizer_for

        estimator = localizer_for(map_args, opts, threaded=True)
    session = sessions.build(opts, persons=[panel], navigator=nav, estimator=estimator)
    session.nav_evaluation = nav_setup.attach_navigation(session, nav)  # sim: collisions, clearance (evaluation only)
    session.want_maps(map_period_s=0.5, debug_period_s=1.0)  # the panel shows them: map >= 1 Hz
    session.extra_config["station"] = True
    desc = session.robot.description
    panel.geom = desc.geometry()
    from spider.paths import default_repertoire
    from spider.station.adapt_runner import AdaptConfig, AdaptRunner

    runner = AdaptRunner(session, panel, candidates, adapt or AdaptConfig(), repertoire=repertoire or default_repertoire(),
                         unavailable=unavailable, description_path=description)
    station = Station(session, panel, limits_for(desc, desc.gait_params()), adapt=runner)
    prepare_wall_clock_process()  # heap frozen (a full GC would hold the GIL ~0.1 s), 1 ms GIL switches (spider/session/realtime.py)
    return session, station




def load_repertoire(path: Path | None) -> tuple[list, str]:
    """(candidate gaits, why there are none) for the "adapt" button. A named folder must hold a usable archive
    (ConfigError); the default folder may be missing (the button is disabled and its tooltip says how to get one)."""
    from spider.adaptation.candidates import from_archive
    from spider.adaptation.map_elites import load_archive
    from spider.errors import ConfigError

    from spider.paths import default_repertoire

    folder = default_repertoire() if path is None else Path(path)
    how = "build one with `spider repertoire --out runs/repertoire`, or start the station with --repertoire DIR"
    # (the shipped data/repertoire is the fallback; only a checkout without it reaches "no gait repertoire")
    if not (folder / "archive.npz").is_file():
        if path is not None:
            raise ConfigError(f"--repertoire {path}: no archive.npz there (build one with `spider repertoire --out DIR`)")
        return [], f"no gait repertoire in {folder}: {how}"
    try:
        archive, _ = load_archive(folder / "archive.npz")
    except ValueError as exc:
        raise ConfigError(f"--repertoire: {exc}") from None
    candidates = from_archive(archive)
    if not candidates and path is not None:
        raise ConfigError(f"--repertoire {path}: no elite walked forward in the twin; nothing to adapt from")
    return candidates, "" if candidates else f"the repertoire in {folder} has no gait that walked forward: {how}"


def finish(session: Any, write_outputs: bool = True) -> dict | None:
    """After ``session.run()`` (which closed the robot and the stream): the run's outputs, metrics returned."""
    from spider.session import nav_setup
    from spider.session.session import collect, write

    if not write_outputs:
        return None
    evaluation = getattr(session, "nav_evaluation", None)
    run_metrics, config = collect(session)
    navigator = session.stack.navigator
    if navigator is not None:
        run_metrics.update(nav_setup.navigation_metrics(navigator, evaluation))
    return write(session, run_metrics=run_metrics, config=config, echo=None)


def run(args: argparse.Namespace) -> int:
    import threading

    from spider.errors import ConfigError
    from spider.link.address import check_bindable

    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration must be > 0 s, got {args.duration:g}")
    if not args.adapt_budget_s > 0:
        raise ConfigError(f"--adapt-budget-s must be > 0 s, got {args.adapt_budget_s:g}")
    check_bindable(*args.bind, reuse_address=True, flag="--bind")  # the port is free and the address ours, before the robot opens
    from spider.station.adapt_runner import AdaptConfig
    from spider.station.server import ServerThread
    session, station = build(args.backend, args.world, args.seed, args.key, args.out, map_args=args,
                             shadow=args.shadow, shadow_description=args.shadow_description, description=args.description,
                             repertoire=args.repertoire, adapt=AdaptConfig(budget_s=args.adapt_budget_s), take_offers=args.adapt)
    host, port = args.bind
    server = ServerThread(station.app, host, port).start()
    if host not in ("127.0.0.1", "localhost", "::1"):
        print(f"spider station: WARNING: serving on {host}, reachable from other machines; anyone with the URL can drive the robot",
              file=sys.stderr, flush=True)
    print(f"spider station: open {server.url(station.token)}", flush=True)
    if args.duration is not None:
        timer = threading.Timer(args.duration, lambda: setattr(station.panel, "done", True))
        timer.daemon = True
        timer.start()
    from spider.session.realtime import realtime_priority

    from spider.robot.lifecycle import deferred

    try:
        with realtime_priority() as got:  # this thread runs the loop
            session.extra_config["loop_thread"] = got
            session.run()  # a stop signal (Ctrl-C, SIGTERM, SIGHUP) ends it as --duration does
    finally:
        with deferred():  # the session's outputs are written however the loop ended
            server.stop()
            metrics = finish(session) or {}
            print(f"spider station: stopped; outputs in {session.out_dir} (ticks {metrics.get('ticks')}, overruns {metrics.get('tick_overruns')})",
                  file=sys.stderr, flush=True)
    return 0
