"""What the shadow twin needs of a predictor: a nominal robot model that takes the same joint targets.

The sim's is spider_sim/shadow_model.py (a second MuJoCo twin, no lidar); the session opens it
through spider/session/backends.py, so spider/twin never names a backend.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Predictor(Protocol):
    """A nominal model stepped tick for tick with the targets the robot was sent."""

    def step(self, q_targets: np.ndarray, powered: bool, dt: float) -> np.ndarray:
        """Send (8, 3) joint targets [rad] and servo power, advance ``dt`` [s]; -> body pose (3,) [m, m, rad]."""
        ...

    def pose(self) -> np.ndarray:
        """The model's body pose now (3,) [m, m, rad] in its own frame."""
        ...

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) copies: a diagnosis replays a window from here."""
        ...

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        ...

    def reanchor(self, pose: np.ndarray) -> None:
        """Carry the model (legs and all) to body pose (3,) [m, m, rad]; joints and height kept."""
        ...

    def anchored(self, qpos: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """``qpos`` with the body carried to ``pose`` (3,): the start state of a window re-anchored to the estimate."""
        ...

    description: Any  # the nominal robot description the model was built from
