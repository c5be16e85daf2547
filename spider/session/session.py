"""One run of the stack, in four steps: ``build`` -> ``Session.run`` -> ``collect`` -> ``write``.

``build(opts)`` checks everything that can be wrong before the robot starts, then opens the backend
and puts together the gait, the command stack (the command file or route as its script, plus any
person sources and a navigator), the pose estimator (a SLAM runner unless one is given), the
state stream with its observers (progress bar, msgpack recorder, Rerun viewer) and the control
loop. ``session.run()`` runs the loop with the robot powered down on every way out (normal end,
error, Ctrl-C, SIGTERM, SIGHUP: spider.robot.lifecycle). ``collect`` finishes the estimator (final
optimisation) and gathers metrics and configuration; ``write`` writes the outputs of DESIGN.md.

`spider run` and `spider teleop` are build + run + write; `spider station` and `spider run
--goal/--explore/--map` add persons, a navigator or a localising estimator to ``build``, attach
their observers to ``session.stream`` (or subscribe) and call ``session.want_maps()`` when they
show the map (maps are not made for nobody: in step they cost tick time).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from spider.robot import lifecycle
from spider.runtime.command_source import CommandSource, CommandStack, Navigator, ScriptSource
from spider.errors import ConfigError
from spider.runtime.loop import ControlLoop, LoopConfig, RunRecord, stage_dict
from spider.runtime.protocols import HasTrajectory, MakesFinalMap, PoseEstimator
from spider.runtime.stream import StateStream
from spider.session.options import DEFAULT_WORLD, RunOptions, default_out_dir, default_route, open_backend, shadow_on



class _StopSignalSource:
    """A command source with no opinion that is ``done`` once a stop signal came (spider.robot.lifecycle): the
    loop then ends after its current tick, as at the end of its duration."""

    name = "stop-signal"

    def command(self, t: float) -> None:
        return None

    @property
    def done(self) -> bool:
        return lifecycle.stop_signal() is not None


@dataclass
class Session:
    """Everything one run is made of; built by ``build``."""

    opts: RunOptions
    robot: Any
    gait: Any
    stack: CommandStack
    estimator: PoseEstimator
    stream: StateStream
    loop: ControlLoop
    spawn: np.ndarray  # (3,) start pose of odometry and SLAM, world frame
    out_dir: Path
    world: Any  # spider_sim.worlds.world.World in the sim, else None
    world_name: str | None
    script: ScriptSource | None  # the command file or route, if any
    duration_s: float
    pace: str
    threaded: bool  # the estimator runs beside the loop
    viewer: Any  # the Rerun viewer observer (spider.observers.viz.NullViewer when none)
    recorder: Any = None  # the --record observer (spider.observers.mcap_recorder.open_recorder), or None
    slam_config: Any = None  # slam.SlamConfig of the SLAM runner build made (None for a given estimator)
    twin: Any = None  # the shadow twin (spider.twin.shadow.ShadowTwin) when --shadow, else None
    record: RunRecord | None = None
    trajectory: tuple[np.ndarray, np.ndarray] | None = None  # (stamps (N,), poses (N, 3)) after collect
    final_map: Any = None  # slam.GridMap after collect
    finish_s: float = 0.0
    finish_cpu_s: float = 0.0
    extra_config: dict = field(default_factory=dict)  # what a caller wants in config.json (station, nav, ...)

    def want_maps(self, map_period_s: float = 3.0, debug_period_s: float = 1.0) -> None:
        """An observer shows the map and the matcher's grids: the loop asks the estimator for them at these periods [s]."""
        cfg = self.loop.config
        cfg.map_period_s = min(cfg.map_period_s, float(map_period_s))
        cfg.debug_period_s = min(cfg.debug_period_s, float(debug_period_s))

    @property
    def interrupted(self) -> str | None:
        """Which stop signal ended the run early ('SIGINT', 'SIGTERM', 'SIGHUP'), or None (it ran to its end).

        A Ctrl-C outside ``spider.robot.lifecycle.stop_signals`` (a library caller) is a plain
        KeyboardInterrupt: 'SIGINT'."""
        if self.record is None or not self.record.interrupted:
            return None
        return lifecycle.stop_signal() or "SIGINT"

    def run(self) -> RunRecord:
        """Run the loop; the robot is closed (servos off) and the observers closed however it ends.

        A stop signal ends the run as the end of its duration does (the loop stops ticking, the record
        says ``interrupted``), wherever it comes: in a tick, before the first or during the power-down."""
        stop = _StopSignalSource()
        self.stack.sources.append(stop)
        if self.twin is not None and self.twin.sub is not None:
            self.twin.start()
        try:
            # a stop signal ends the loop between two ticks (the stack is done), never inside a SLAM update;
            # a second one raises, and the loop ends where it is (its own except KeyboardInterrupt)
            with lifecycle.deferred(), lifecycle.powered_down_on_exit(self.robot):  # closes any spider.robot.hal.Robot
                self.record = self.loop.run()
        except KeyboardInterrupt:  # outside the ticks (before the first, in the power-down): the run so far is the run
            self.record = self.loop.record
            self.record.interrupted = True
        finally:
            self.stack.sources.remove(stop)
            with lifecycle.deferred():
                self.stream.close()
                if self.twin is not None:
                    self.twin.close()  # it processes what is queued first
        if stop.done:
            self.record.interrupted = True
        st = self.record.stages
        rec = self.recorder
        st.log = self.stream.busy_s.get(getattr(rec, "name", type(rec).__name__), 0.0) if rec is not None else 0.0
        st.viz = max(st.viz - st.log, 0.0)
        return self.record


def build(opts: RunOptions, *, persons: Iterable[CommandSource] = (), navigator: Navigator | None = None,
          estimator: PoseEstimator | None = None, scripted: bool | None = None, world: Any = None,
          gait: dict | None = None) -> Session:
    """Validate ``opts`` (spider.session.options.RunOptions), open the backend, put the stack together.

    ``persons``: person sources of the stack (keyboard, station), first wins. ``navigator``: turns
    Goal/Explore into walking. ``estimator``: replaces the SLAM runner (a localisation runner).
    ``scripted``: the command file or route drives the run too. Default (None): when ``opts``
    names one (--commands, --route), or when there is neither a person nor a navigator (plain
    `spider run`: the world's built-in route); a station or teleop without --commands/--route
    runs without a script. ``world``: a loaded ``spider_sim.worlds.world.World`` instead of
    ``opts.world`` (evaluation's generated worlds). ``gait``: a ``gait:`` mapping merged over the
    robot description's (`spider adapt`'s trials; it works over udp:// too, where the description is
    the robot's). Raises ConfigError before the robot starts when something is wrong.
    """
    persons = list(persons)
    if scripted is None:
        scripted = bool(opts.commands or opts.route) or (not persons and navigator is None)
    sim = opts.backend == "sim"
    if not sim and opts.world is not None:
        raise ConfigError("--world applies to the sim backend only")
    if world is not None:
        if not sim:
            raise ConfigError("a world applies to the sim backend only")
        world_name = world.name
    else:
        world_name = opts.world or DEFAULT_WORLD
        if sim:
            from spider.session.backends import load_sim_world

            world = load_sim_world(world_name)
    script = None
    if scripted and opts.commands:
        script = ScriptSource.from_file(opts.commands)
    elif scripted:
        if opts.route is None and not sim:
            raise ConfigError("on the robot, give --commands FILE or --route NAME (the built-in routes are written for the sim worlds)")
        script = ScriptSource.from_route(opts.route or default_route(world_name))
    duration_s = opts.duration_s if opts.duration_s is not None else (script.end_s if script is not None else float("inf"))
    if not duration_s > 0:
        raise ConfigError(f"--duration must be > 0 s, got {duration_s}")
    if opts.record is not None:
        from spider.observers.mcap_recorder import SUFFIXES

        if Path(opts.record).suffix.lower() not in SUFFIXES:
            raise ConfigError(f"--record {opts.record}: unknown recording format {Path(opts.record).suffix or '(no suffix)'!r}; "
                              f"valid: {', '.join(SUFFIXES)} (MCAP for Foxglove / ROS 2, msgpack: the older spider log)")
    out_dir = Path(opts.out) if opts.out is not None else default_out_dir()
    shadow_desc = _shadow_description(opts)  # checked before the robot starts
    robot, spawn = open_backend(opts, world)
    try:
        session = _assemble(opts, robot, spawn, world, world_name if sim else None, script, persons, navigator, estimator,
                            duration_s, out_dir, gait)
        if shadow_desc is not None:
            session.twin = _make_twin(session, shadow_desc)
        return session
    except BaseException:
        robot.close()
        raise


def _shadow_description(opts: RunOptions) -> Any:
    """The shadow's nominal description when the shadow runs (faults dropped: it is what the robot should be), else None."""
    if opts.shadow_description is not None and not shadow_on(opts):
        raise ConfigError("--shadow-description needs the shadow twin (--shadow; it is off by default in the sim)")
    if opts.adapt and not shadow_on(opts):
        raise ConfigError("--adapt needs the shadow twin (--shadow; it is off by default in the sim)")
    if not shadow_on(opts):
        return None
    from spider.robot.description import load_description

    return load_description(opts.shadow_description).with_faults(None)


def _make_twin(session: "Session", description: Any) -> Any:
    """The shadow twin on the session's stream, its status in every snapshot (``Snapshot.twin``)."""
    from spider.robot.footprint import footprint_radius_m
    from spider.session.backends import open_shadow_predictor, shadow_diagnoser
    from spider.twin.shadow import ShadowTwin

    try:
        predictor = open_shadow_predictor(description)
    except ConfigError as exc:
        if session.opts.shadow or session.opts.adapt:  # asked for: an error before the robot moves
            raise
        # on by default (real, udp://): a robot computer without MuJoCo still runs, and says why it has no shadow
        print(f"spider: warning: no shadow twin: {exc}", file=sys.stderr, flush=True)
        session.extra_config["shadow"] = {"off": str(exc)}
        return None
    # beside the loop in its own thread when the wall clock paces it; in step in a headless sim run (deterministic)
    twin = ShadowTwin(predictor, session.stream if session.threaded else None,
                      diagnose=shadow_diagnoser(description), footprint_m=footprint_radius_m(description))
    if not session.threaded:
        session.stream.attach(twin)
    session.loop.twin = twin
    session.loop.config.adapt = bool(session.opts.adapt)  # the loop takes the diagnosis' offers (LegLost)
    session.want_maps(map_period_s=5.0, debug_period_s=math.inf)  # the diagnosis scores the scans against the estimator's map
    session.extra_config["shadow"] = {"description": str(description.source) if description.source else None,
                                      "thresholds": twin.th.to_dict()}
    return twin


def _assemble(opts: Any, robot: Any, spawn: np.ndarray, world: Any, world_name: str | None, script: ScriptSource | None,
              persons: list, navigator: Navigator | None, estimator: PoseEstimator | None, duration_s: float,
              out_dir: Path, gait_settings: dict | None = None) -> Session:
    """The parts around an open robot."""
    from gait.engine import GaitEngine
    from spider.observers.mcap_recorder import McapRecorder, open_recorder
    from spider.observers.progress import Progress
    from spider.observers.viz import NullViewer, RerunViewer

    sim = world is not None
    desc = robot.description
    if gait_settings:
        from gait.params import gait_params_from, merge_gait_settings

        try:
            params = gait_params_from(merge_gait_settings(desc.gait_defaults, gait_settings), desc.stance_foot_radius_m,
                                      desc.stance_body_height_m, desc.foot_radius_m)
        except ValueError as exc:
            raise ConfigError(f"gait settings: {exc}") from None
    else:
        params = desc.gait_params()
    gait = GaitEngine(desc.geometry(), params)
    threaded = opts.realtime or not sim
    slam_config = None
    if estimator is None:
        from slam import SlamConfig, SlamEngine
        from spider.estimators.slam_runner import make_slam_runner

        slam_config = SlamConfig.for_lidar_360()
        estimator = make_slam_runner(SlamEngine(slam_config, initial_pose=spawn), threaded=threaded)
    stack = CommandStack(sources=[script] if script is not None else [], persons=persons, navigator=navigator)
    pace = "wall" if not sim else ("realtime" if opts.realtime else "sim")
    loop_cfg = LoopConfig(duration_s=duration_s, pace=pace)
    stream = StateStream()
    stream.attach(Progress(duration_s, enabled=opts.progress))
    recorder = open_recorder(opts.record, description=desc, world=world_name, spawn=spawn, seed=opts.seed,
                             rate_hz=loop_cfg.rate_hz)  # .mcap (ROS 2 messages) or .msgpack (spider log), by suffix
    if recorder is not None:
        stream.attach(recorder)
    viewer: Any = NullViewer()
    if opts.rrd or opts.viz:
        viewer = stream.attach(RerunViewer(desc, rrd_path=opts.rrd, spawn=opts.viz, truth_grid=world.grid if sim else None,
                                           robot=robot if sim else None))
    truth = None
    if sim:
        from spider.runtime.truth import SimTruth

        truth = SimTruth(robot)
    loop = ControlLoop(robot, gait, stack, estimator, stream, spawn, loop_cfg, truth=truth)
    session = Session(opts=opts, robot=robot, gait=gait, stack=stack, estimator=estimator, stream=stream, loop=loop,
                      spawn=np.asarray(spawn, dtype=float), out_dir=out_dir, world=world, world_name=world_name, script=script,
                      duration_s=duration_s, pace=pace, threaded=threaded, viewer=viewer, slam_config=slam_config,
                      recorder=recorder)
    if isinstance(recorder, McapRecorder):
        session.want_maps(map_period_s=5.0, debug_period_s=float("inf"))  # it records /map (at most every 5 s)
    if opts.rrd or opts.viz:
        session.want_maps()  # the viewer shows them (as it asked for them before: map every 3 s, grids every 1 s)
    return session


def collect(session: Session, record: RunRecord | None = None) -> tuple[dict, dict]:
    """Finish the estimator (final optimisation, map), hand the viewer the result; (run metrics, config)."""
    with lifecycle.deferred():  # a stop signal now must not cost the run's map: it is recorded, the command exits 128 + n after
        return _collect(session, record)


def _collect(session: Session, record: RunRecord | None) -> tuple[dict, dict]:
    from spider.session.outputs import MAP_RESOLUTION_M

    rec = record if record is not None else session.record
    if rec is None:  # session.run() never returned (a stop signal before the loop started, or an error): the run so far
        rec = session.record = session.loop.record
        rec.interrupted = rec.interrupted or lifecycle.stop_signal() is not None
    est, opts = session.estimator, session.opts
    t0, cpu0 = time.perf_counter(), time.process_time()
    est.finish()
    stamps, poses = est.trajectory() if isinstance(est, HasTrajectory) else (np.zeros(0), np.zeros((0, 3)))
    slam_map = est.final_map(MAP_RESOLUTION_M) if isinstance(est, MakesFinalMap) and len(stamps) else None
    session.finish_s, session.finish_cpu_s = time.perf_counter() - t0, time.process_time() - cpu0
    session.trajectory, session.final_map = (stamps, poses), slam_map
    sim = session.world is not None
    truth = np.asarray(rec.truth_at_scan).reshape(-1, 3) if sim else None
    session.viewer.final(rec.t_end, slam_map, poses, truth)  # then the viewer disconnects
    wall_s = rec.wall_s + session.finish_s
    run_metrics = {
        "sim_s": round(rec.sim_s, 6),
        "wall_s": round(wall_s, 3),
        "rtf": rec.sim_s / wall_s if wall_s > 0 else None,
        "cpu_s": round(rec.cpu_s + session.finish_cpu_s, 3),
        "scans": len(rec.scan_stamps),
        "scans_mapped": len(stamps),
        "dropped_scans": est.dropped,
        "loop_closures": est.loop_closures,
        "distance_m": round(session.loop.distance_m, 4),
        "falls": rec.falls,
        "min_stability_margin_m": round(rec.min_stability_margin_m, 4) if math.isfinite(rec.min_stability_margin_m) else None,
        **_legs_at_end(session.gait),
        "ticks": rec.ticks,
        "tick_overruns": rec.overruns if session.pace != "sim" else None,
        "ik_clamped_ticks": int(getattr(session.gait, "ik_clamped_ticks", 0)),
        "interrupted": session.interrupted,  # the stop signal's name, or null
        "ignored_loop_commands": len(rec.ignored),
        "stage_wall_s": {**{k: round(v, 4) for k, v in stage_dict(rec.stages).items()},
                         "slam_engine": round(float(getattr(est, "busy_s", 0.0)), 4), "slam_finish": round(session.finish_s, 4)},
    }
    if session.twin is not None:
        run_metrics["twin"] = {**session.twin.metrics(), "adapted": list(rec.adapted)}  # offers the loop took (--adapt)
    script = session.script
    desc = session.robot.description
    config = {
        "backend": opts.backend,
        "world": session.world_name,
        "world_yaml": str(session.world.yaml_path) if sim else None,
        "spawn": session.spawn.tolist(),
        "seed": opts.seed,
        "source": script.name if script is not None else ", ".join(s.name for s in session.stack.persons) or "none",
        "persons": [s.name for s in session.stack.persons],
        "navigator": type(session.stack.navigator).__name__ if session.stack.navigator is not None else None,
        "commands": [f"{c.t_s:g} {c.command}" for c in script.commands] if script is not None else [],
        "duration_s": session.duration_s,
        "rate_hz": session.loop.config.rate_hz,
        "pace": session.pace,
        "slam_runner": "threaded" if session.threaded else "in-step",
        "estimator": type(est).__name__,
        "slam": session.slam_config.to_dict() if session.slam_config is not None else None,
        "gait": asdict(session.gait.params),
        "description": str(desc.source) if desc.source else None,
        "out": str(session.out_dir),
        "rrd": str(opts.rrd) if opts.rrd else None,
        "viz": opts.viz,
        "record": str(opts.record) if opts.record else None,
        "command_line": sys.argv,
        **session.extra_config,
    }
    return run_metrics, config


def write(session: Session, record: RunRecord | None = None, run_metrics: dict | None = None, config: dict | None = None,
          echo: Callable[[str], Any] | None = print) -> dict:
    """Write the run's outputs (map, trajectories, metrics.json, config.json); ``collect`` first if not given."""
    with lifecycle.deferred():
        return _write(session, record, run_metrics, config, echo)


def _write(session: Session, record: RunRecord | None, run_metrics: dict | None, config: dict | None,
           echo: Callable[[str], Any] | None) -> dict:
    from spider.session.outputs import write_outputs
    from spider.observers.progress import summary_lines

    if run_metrics is None or config is None:
        run_metrics, config = collect(session, record)
    rec = record if record is not None else session.record
    stamps, poses = session.trajectory
    sim = session.world is not None
    metrics = write_outputs(
        session.out_dir, slam_stamps=stamps, slam_poses=poses, slam_map=session.final_map,
        scan_stamps=np.asarray(rec.scan_stamps), odom_poses=np.asarray(rec.odom_at_scan).reshape(-1, 3),
        truth_poses=np.asarray(rec.truth_at_scan).reshape(-1, 3) if sim else None,
        truth_map=session.world.grid if sim else None, run_metrics=run_metrics, config=config,
    )
    if echo is not None:
        for line in summary_lines(metrics, str(session.out_dir)):
            echo(line)
    return metrics


def execute(opts: RunOptions, persons: Any = (), echo=print, scripted: bool | None = None) -> tuple[Path, dict]:
    """build -> run -> write ; returns (out dir, metrics).

    ``persons``: person command sources (teleop passes the keyboard); ``scripted``: whether the
    command file or route drives the run as well (default: see ``spider.session.session.build``).
    """
    session = build(opts, persons=persons, scripted=scripted)
    record = session.run()
    return session.out_dir, write(session, record, echo=echo)


def _legs_at_end(gait: Any) -> dict:
    """metrics.json's lost legs at the run's end, and those of them that drag (a limp femur cannot lift its leg)."""
    from spider.robot.description import LEG_NAMES

    lost = [LEG_NAMES[i] for i in gait.lost_legs]
    drag = [LEG_NAMES[i] for i in gait.lost_legs if i in gait.params.dragging_legs]
    return {"lost_legs": lost, "dragging_legs": [f"{leg} drags: cannot be lifted, trailed along the walk" for leg in drag]}
