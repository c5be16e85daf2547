"""The gait engine walking the MuJoCo twin with a ground-truth trace: for the walking tests and the gait benchmark.

Built on spider/runtime/drive.py (the bare 50 Hz loop) and spider/robot/fall.py (the one definition of a fall).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from gait import commands as cmd
from gait.engine import GaitEngine
from spider.runtime.drive import DT, drive
from spider.robot.fall import fell


@dataclass
class Trace:
    """Ground truth sampled every tick while the engine walked."""

    t: list = field(default_factory=list)
    pose: list = field(default_factory=list)  # (x, y, yaw)
    height: list = field(default_factory=list)
    rpy: list = field(default_factory=list)
    power_w: list = field(default_factory=list)  # sum |tau * omega|
    torque: list = field(default_factory=list)  # max |tau| over the servos
    odom: list = field(default_factory=list)  # engine odometry pose
    contacts: list = field(default_factory=list)  # (8,) bool, sim foot contacts
    mid_swing: list = field(default_factory=list)  # (8,) bool, engine has the leg in the middle half of its swing

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}

    def fell(self) -> bool:
        """A fall (spider/robot/fall.py) at any tick."""
        return fell(self.height, self.rpy)


def make_engine(robot) -> GaitEngine:
    """The engine for the robot's description (defaults from its gait: section)."""
    d = robot.description
    return GaitEngine(d.geometry(), d.gait_params())


def make_sim(world: str = "room", seed: int = 0):
    """A powered SimRobot standing at neutral (lidar off for speed) and its gait engine."""
    from spider_sim.robot import SimRobot

    robot = SimRobot(world=world, seed=seed, lidar=False)
    engine = make_engine(robot)
    robot.command_joints(engine.q)
    robot.set_servo_power(True)
    run(robot, engine, None, 0.5)
    return robot, engine


def run(robot, engine: GaitEngine, command: cmd.GaitCommand | Callable[[float], cmd.GaitCommand | None] | None,
        duration_s: float, trace: Trace | None = None, until: Callable[[], bool] | None = None) -> Trace:
    """Tick engine -> robot for ``duration_s`` [s] (or until ``until()``); ``command`` sent first, or a function of time."""
    trace = trace if trace is not None else Trace()

    def sample(_k: int) -> None:
        tau, w = robot.actuator_torques(), robot.joint_velocities()
        trace.t.append(robot.now())
        trace.pose.append(robot.true_pose())
        trace.height.append(robot.body_height())
        trace.rpy.append(robot.body_rpy())
        trace.power_w.append(float(np.sum(np.abs(tau * w))))
        trace.torque.append(float(np.max(np.abs(tau))))
        trace.odom.append(engine.odometry()[0])
        trace.contacts.append(robot.foot_contacts())
        swing_s = (engine.phases - engine.duty) / (1.0 - engine.duty)
        trace.mid_swing.append(~engine.in_stance & (swing_s > 0.25) & (swing_s < 0.75))

    drive(robot, engine, command, duration_s, DT, on_tick=sample, until=until)
    return trace


def stand_up(robot, engine: GaitEngine, timeout_s: float = 4.0) -> Trace:
    """Servo power on from lying: the engine's sit pose first, then its height slews up to neutral."""
    q = engine.step(cmd.ServoPower(True), DT)
    robot.command_joints(q)
    robot.set_servo_power(True)
    return run(robot, engine, None, timeout_s, until=lambda: engine.standing_still)
