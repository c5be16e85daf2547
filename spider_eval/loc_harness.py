"""Drive the twin and feed an estimator (the localisation tests and scripts/bench_localize.py).

The MuJoCo twin with its lidar and its gait engine, ticked by spider/runtime/drive.py (the one bare
control loop); after each tick the gait odometry and the ground truth are sampled, and each new
scan becomes a ScanEvent as spider/runtime/loop.py makes it (odometry in the world frame at the spawn pose,
at the scan's stamp; the covariance of the odometry increment since the previous scans), handed to
``estimator.submit``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from gait import commands as cmd
import se2
from spider.runtime import drive as bare
from spider.runtime.loop import PoseHistory, world_cov
from spider.runtime.stream import ScanEvent

DT = bare.DT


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


def route_command(route: str) -> Callable[[float], cmd.GaitCommand | None]:
    """A built-in route as a function of time (the command whose line was reached last)."""
    from spider.runtime.command_source import ScriptSource

    return ScriptSource.from_route(route).command


def make_twin(world: str = "office", seed: int = 0):
    """SimRobot with its lidar, standing and powered, and its gait engine; returns (robot, engine, spawn)."""
    from spider_sim.robot import SimRobot
    from spider_eval.trace import make_engine

    robot = SimRobot(world=world, seed=seed, lidar=True)
    engine = make_engine(robot)
    robot.command_joints(engine.q)
    robot.set_servo_power(True)
    return robot, engine, np.asarray(robot.world.spawn, dtype=float)


class _ScanFeed:
    """The loop's sampling after each tick: odometry and truth histories, scans -> ScanEvents."""

    def __init__(self, robot, engine, spawn: np.ndarray, estimator, out: Drive) -> None:  # noqa: ANN001
        self.robot, self.engine, self.spawn, self.estimator, self.out = robot, engine, spawn, estimator, out
        self.odom, self.truth = PoseHistory(), PoseHistory()
        pose, cov = engine.odometry()
        self.odom.add(robot.now(), pose)
        self.truth.add(robot.now(), np.array(robot.true_pose()))
        self._at_last_scan = (np.array(pose, dtype=float), np.array(cov, dtype=float))

    def tick(self) -> None:
        now = self.robot.now()
        pose_now, cov_now = self.engine.odometry()
        self.odom.add(now, pose_now)
        self.truth.add(now, np.array(self.robot.true_pose()))
        scans = self.robot.scans()
        if not scans:
            return
        prev_pose, prev_cov = self._at_last_scan
        self._at_last_scan = (np.array(pose_now, dtype=float), np.array(cov_now, dtype=float))
        cov = world_cov(float(self.spawn[2]), se2.increment_cov(prev_pose, prev_cov, pose_now, cov_now))
        for scan in scans:
            odom = se2.compose(self.spawn, self.odom.at(scan.stamp))
            truth = self.truth.at(scan.stamp)
            self.estimator.submit(ScanEvent(scan, odom, cov, truth))
            self.out.stamps.append(float(scan.stamp))
            self.out.estimates.append(np.array(self.estimator.latest.pose, dtype=float))
            self.out.truth.append(truth)
            self.out.odom.append(odom)


def drive(robot, engine, spawn: np.ndarray, estimator, command: Callable[[float], cmd.GaitCommand | None],
          duration_s: float, events: dict[float, Callable[[], None]] | None = None, out: Drive | None = None) -> Drive:
    """Tick for ``duration_s`` [s] (spider.runtime.drive.drive): command(t) -> gait -> twin; every scan -> estimator.submit.

    ``events``: {time [s] since the start: callable} run once between the ticks when the time is
    reached (teleport the twin, SetPose ...).
    """
    out = out if out is not None else Drive()
    feed = _ScanFeed(robot, engine, spawn, estimator, out)
    t0 = robot.now()
    pending = sorted((events or {}).items(), key=lambda e: e[0])

    def run_due() -> None:
        while pending and pending[0][0] <= robot.now() - t0 + 1e-9:
            pending.pop(0)[1]()

    def on_tick(_k: int) -> None:
        feed.tick()
        run_due()  # before the next tick, as at the top of the loop's tick

    run_due()
    bare.drive(robot, engine, command, duration_s, DT, on_tick=on_tick)
    return out
