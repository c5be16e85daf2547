"""What the loop needs of its collaborators, as protocols: gait, estimator, command stack, truth.

The loop knows none of them by name: the session plugs in a gait engine, a SLAM or localisation
runner, a command stack with or without a navigator, and in the sim a truth provider. Optional
features are small protocols of their own, checked once with ``isinstance`` (all are
``runtime_checkable``), as the robot's ``LidarModeControl`` is in spider/robot/hal.py.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from spider.runtime.stream import GridLike, ScanEvent, Truth
from spider.runtime.vocabulary import Command, LoopCommand


@runtime_checkable
class GaitLike(Protocol):
    """What the loop needs of a gait (gait.engine.GaitEngine is one)."""

    height_m: float  # coxa-axis height now [m] (slews up when the servos come on)
    phases: np.ndarray  # (8,) leg phases [0, 1)
    params: Any  # has body_height_m: the standing height [m]
    stability_margin_m: float  # static stability margin now [m] (CoM to the support polygon's edge; NaN while limp)
    lost_legs: tuple[int, ...]  # legs (0..7) folded now (LegLost)

    def step(self, command: Command | None, dt: float) -> np.ndarray:
        """Advance ``dt`` [s] under ``command`` -> joint targets (8, 3) [rad] (a fresh array)."""
        ...

    def odometry(self) -> tuple[np.ndarray, np.ndarray]:
        """Commanded body motion integrated: pose (3,) [m, m, rad] in the gait's start frame, covariance (3, 3)."""
        ...


class EstimatedPose(Protocol):
    stamp: float  # robot time of the scan it belongs to [s]
    pose: np.ndarray  # (3,) [m, m, rad], world frame


@runtime_checkable
class PoseEstimator(Protocol):
    """The estimator slot: a SLAM runner (spider/estimators/slam_runner.py) or a localisation runner."""

    latest: EstimatedPose | None  # pose of the newest processed scan
    latest_map: GridLike | None  # map last made by request_map, or None
    loop_closures: int
    dropped: int  # scans dropped by a full queue

    def submit(self, event: ScanEvent) -> None:
        """One scan with its odometry prior; must not block the tick for long when paced."""
        ...

    def request_map(self, resolution_m: float) -> None:
        """Ask for a fresh ``latest_map`` at ``resolution_m`` [m/cell] (at once or soon)."""
        ...

    def debug(self) -> dict:
        """Matcher debug grids (correlation_grid, score_grid), possibly empty."""
        ...

    def finish(self) -> None:
        """Process what is queued and finish (final optimisation)."""
        ...


@runtime_checkable
class HandlesLoopCommands(Protocol):
    """An estimator that acts on loop commands (a localiser: SetPose, GlobalLocalize)."""

    def handle(self, command: LoopCommand) -> bool:
        """True when it acted on ``command``."""
        ...


@runtime_checkable
class ReportsView(Protocol):
    """An estimator with something to show beside the pose (a localiser's particles: Snapshot.localization)."""

    def extra(self) -> Any:
        ...


@runtime_checkable
class HasTrajectory(Protocol):
    """An estimator whose result after ``finish`` is a trajectory (every estimator here)."""

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """Stamps (N,) [s] and poses (N, 3) of every processed scan."""
        ...


@runtime_checkable
class MakesFinalMap(Protocol):
    """An estimator that makes a map at the end (SLAM)."""

    def final_map(self, resolution_m: float) -> GridLike:
        ...


@runtime_checkable
class NavigatorStatus(Protocol):
    """A navigator as the loop sees it: its status for the snapshot (Snapshot.nav)."""

    def status_dict(self) -> dict:
        ...


@runtime_checkable
class CommandStackLike(Protocol):
    """The command stack (spider/runtime/command_source.py): person > navigator > script."""

    done: bool  # a source says the run is over
    source_name: str  # who gave the last command
    status: str  # a short note for the status line
    navigator: Any  # a NavigatorStatus, or None

    def command(self, t: float) -> Command | None:
        """The gait command in force at run time ``t`` [s]."""
        ...

    def pop_events(self) -> list[LoopCommand]:
        """Loop commands that arrived since the last call (mapping, lidar mode, pose ...)."""
        ...


@runtime_checkable
class TruthProvider(Protocol):
    """Sim-only ground truth, built by the session from the sim backend (spider/runtime/truth.py)."""

    def sample(self) -> Truth:
        """Ground truth now."""
        ...
