"""Drive the twin and feed an estimator (the localisation tests and scripts/bench_localize.py).

The MuJoCo twin with its lidar, the gait engine at 50 Hz, the gait odometry put in the world
frame at the spawn pose and sampled (with the ground truth) at each scan's stamp, as spider/loop.py
does; each scan goes to ``estimator.submit(ScanEvent)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from gait import commands as cmd
import se2
from spider.loop import PoseHistory, world_cov
from spider.stream import ScanEvent

DT = 0.02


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


def route_command(route: str) -> Callable[[float], cmd.Command | None]:
    """A built-in route as a function of time (the command whose line was reached last)."""
    from spider.command_source import ScriptSource

    return ScriptSource.from_route(route).command


def make_twin(world: str = "office", seed: int = 0):
    """SimRobot with its lidar, standing and powered, and its gait engine; returns (robot, engine, spawn)."""
    from spider_sim.robot import SimRobot
    from walk_helpers import make_engine

    robot = SimRobot(world=world, seed=seed, lidar=True)
    engine = make_engine(robot)
    robot.command_joints(engine.q)
    robot.set_servo_power(True)
    return robot, engine, np.asarray(robot.world.spawn, dtype=float)


def drive(robot, engine, spawn: np.ndarray, estimator, command: Callable[[float], cmd.Command | None],
          duration_s: float, events: dict[float, Callable[[], None]] | None = None, out: Drive | None = None) -> Drive:
    """Tick for ``duration_s`` [s]: command(t) -> gait -> twin; every scan -> estimator.submit(ScanEvent).

    ``events``: {time [s]: callable} run once when the time is reached (teleport the twin, SetPose ...).
    """
    out = out if out is not None else Drive()
    odom_h, truth_h = PoseHistory(), PoseHistory()
    t0 = robot.now()
    odom0 = engine.odometry()[0].copy()
    odom_h.add(t0, np.zeros(3))
    truth_h.add(t0, np.array(robot.true_pose()))
    pending = sorted((events or {}).items())
    n = int(round(duration_s / DT))
    for k in range(n):
        t = robot.now()
        while pending and pending[0][0] <= t - t0 + 1e-9:
            pending.pop(0)[1]()
        robot.command_joints(engine.step(command(t - t0), DT))
        robot.sleep_until(t0 + (k + 1) * DT)
        now = robot.now()
        odom_h.add(now, se2.relative(odom0, engine.odometry()[0]))
        truth_h.add(now, np.array(robot.true_pose()))
        scans = robot.scans()
        if not scans:
            continue
        cov = world_cov(float(spawn[2]), engine.odometry()[1])
        for scan in scans:
            odom = se2.compose(spawn, odom_h.at(scan.stamp))
            truth = truth_h.at(scan.stamp)
            estimator.submit(ScanEvent(scan, odom, cov, truth))
            out.stamps.append(float(scan.stamp))
            out.estimates.append(np.array(estimator.latest.pose, dtype=float))
            out.truth.append(truth)
            out.odom.append(odom)
    return out
