"""spider_sim: the MuJoCo backend of the robot contract (``SimRobot``), worlds and the spider model.

Heavy modules load on first use: ``from spider_sim import SimRobot`` imports MuJoCo only then.
"""

from __future__ import annotations

from typing import Any

__all__ = ["SimRobot"]


def __getattr__(name: str) -> Any:
    if name == "SimRobot":
        from spider_sim.robot import SimRobot

        return SimRobot
    raise AttributeError(f"module 'spider_sim' has no attribute '{name}'")

# Gymnasium envs (spider/Walk-v0, spider/GaitTune-v0): registered on import, MuJoCo loads on make().
try:
    from spider_sim.envs import register_envs

    register_envs()
except ImportError:  # gymnasium missing: the backend still works
    pass
