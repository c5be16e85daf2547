"""Drive the twin and feed an estimator on `spider run`'s own loop (the localisation tests and scripts/bench_localize.py).

``drive`` runs spider/runtime/loop.py's ``ControlLoop`` configured for evaluation: the twin (already
standing and powered, ``make_twin``), its gait engine, the given estimator in step, sim truth,
a command function as the script, actions at given run times (teleport the twin ...), and a
``ScanLog`` observer that keeps, per scan, the stamp, the estimate, the truth and the odometry.
Each scan reaches the estimator exactly as in `spider run`: odometry in the world frame at the
spawn pose at the scan's stamp, with the covariance of the motion since the previous scans.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

import se2
from spider.robot.hal import TICK_S
from spider.runtime.command_source import CommandStack
from spider.runtime.loop import ControlLoop, LoopConfig
from spider.runtime.stream import ScanEvent, Snapshot, StateStream
from spider.runtime.truth import SimTruth
from spider.runtime.vocabulary import Command
from spider_eval.slot import PosesOnly

DT = TICK_S


@dataclass
class Drive:
    """What one drive collected: per scan, the stamp, the estimate and the truth."""

    stamps: list = field(default_factory=list)
    estimates: list = field(default_factory=list)  # (3,) estimator pose after the scan
    truth: list = field(default_factory=list)  # (3,) true pose at the stamp
    odom: list = field(default_factory=list)  # (3,) world-frame odometry at the stamp

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.asarray(self.stamps), np.asarray(self.estimates).reshape(-1, 3), np.asarray(self.truth).reshape(-1, 3)

    def errors(self) -> tuple[np.ndarray, np.ndarray]:
        """Position [m] and |yaw| [rad] errors per scan."""
        _, est, tru = self.arrays()
        d = se2.relative(tru, est)
        return np.hypot(d[:, 0], d[:, 1]), np.abs(d[:, 2])


def route_command(route: str) -> Callable[[float], Command | None]:
    """A built-in route as a function of time (the command whose line was reached last)."""
    from spider.runtime.command_source import ScriptSource

    return ScriptSource.from_route(route).command


def make_twin(world: str = "office", seed: int = 0):  # noqa: ANN201
    """SimRobot with its lidar, standing and powered, and its gait engine; returns (robot, engine, spawn)."""
    from spider_eval.trace import make_engine
    from spider_sim.robot import SimRobot

    robot = SimRobot(world=world, seed=seed, lidar=True)
    engine = make_engine(robot)
    robot.command_joints(engine.q)
    robot.set_servo_power(True)
    return robot, engine, np.asarray(robot.world.spawn, dtype=float)


class FunctionSource:
    """A command function of the run time as a script source of the stack."""

    name = "script"
    done = False

    def __init__(self, command: Callable[[float], Command | None]) -> None:
        self._command = command

    def command(self, t: float) -> Command | None:
        return self._command(t)


class EstimatorSlot(PosesOnly):
    """Any object with ``submit`` and ``latest`` (a bare engine wrapper, a tee of runners) in the loop's estimator slot."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner

    @property
    def latest(self) -> Any:
        return self.inner.latest

    def submit(self, event: ScanEvent) -> None:
        self.inner.submit(event)


class ScanLog:
    """Observer: per scan of each snapshot, the stamp, the estimate after it, the truth and the odometry at it."""

    name = "scan-log"

    def __init__(self, out: Drive, estimator: Any) -> None:
        self.out, self.estimator = out, estimator

    def publish(self, snap: Snapshot) -> None:
        if not snap.scans:
            return
        estimate = np.array(self.estimator.latest.pose, dtype=float)
        for event in snap.scans:  # in the sim one revolution ends per tick at most: the estimate is that scan's
            self.out.stamps.append(float(event.scan.stamp))
            self.out.estimates.append(estimate)
            self.out.truth.append(event.truth)
            self.out.odom.append(event.odom)

    def close(self) -> None:
        pass


def drive(robot: Any, engine: Any, spawn: np.ndarray, estimator: Any, command: Callable[[float], Command | None],
          duration_s: float, events: dict[float, Callable[[], None]] | None = None, out: Drive | None = None) -> Drive:
    """Tick for ``duration_s`` [s] on the loop: command(t) -> gait -> twin; every scan -> estimator.submit.

    ``events``: {time [s] since the start: callable} run once at the top of the first tick at or
    after that time (teleport the twin, SetPose ...).
    """
    out = out if out is not None else Drive()
    slot = estimator if _fills_slot(estimator) else EstimatorSlot(estimator)
    stream = StateStream()
    stream.attach(ScanLog(out, slot))
    loop = ControlLoop(robot, engine, CommandStack([FunctionSource(command)]), slot, stream, spawn,
                       LoopConfig(duration_s=duration_s, pace="sim", power_on_at_start=False), truth=SimTruth(robot))
    for t, action in sorted((events or {}).items(), key=lambda e: e[0]):
        loop.at(t, lambda _loop, action=action: action())
    loop.run()
    stream.close()
    return out


def _fills_slot(estimator: Any) -> bool:
    return all(hasattr(estimator, a) for a in ("latest", "latest_map", "loop_closures", "dropped", "request_map", "debug"))
