"""Open a robot backend by name: ``sim``, ``real`` or ``udp://HOST:PORT`` (imports are lazy)."""

from __future__ import annotations

from typing import Any

from spider.errors import ConfigError
from spider.robot.hal import Robot

BACKENDS = "sim, real, udp://HOST:PORT"


def open_robot(backend: str = "sim", **options: Any) -> Robot:
    """Create the named backend. Options go to its constructor (e.g. world=, seed= for the sim)."""
    if backend == "sim":
        from spider_sim.robot import SimRobot

        return SimRobot(**options)
    if backend == "real":
        from spider_real.robot import RealRobot

        return RealRobot(**options)
    if backend.startswith("udp://"):
        from spider.link.station import StationRobot

        return StationRobot(backend, **options)
    raise ConfigError(f"unknown backend '{backend}'; choose one of: {BACKENDS}")
