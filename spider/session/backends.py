"""Open a robot backend by name: ``sim``, ``real`` or ``udp://HOST:PORT`` (imports are lazy).

The one place of the product (with the CLI's serve and calibrate) that names spider_sim or
spider_real: the sim's worlds and its gait trials are opened here too, so everything else stays
importable on a PC without MuJoCo and on a Pi without the sim (tests/test_layers.py).
"""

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


def load_sim_world(name_or_path: Any) -> Any:
    """A sim world (spider_sim.worlds.world.World) by built-in name or map YAML path."""
    from spider_sim.worlds.world import load_world

    return load_world(name_or_path)


def builtin_sim_worlds() -> list[str]:
    """Names of the sim's built-in worlds."""
    from spider_sim.worlds.world import builtin_worlds

    return list(builtin_worlds())


def evaluate_gait_in_sim(*args: Any, **kwargs: Any) -> dict[str, Any]:
    """One gait trial in the twin (spider_sim.envs.gait_eval.evaluate_gait): what `spider sweep` runs per trial."""
    from spider_sim.envs.gait_eval import evaluate_gait

    return evaluate_gait(*args, **kwargs)


def open_shadow_predictor(description: Any) -> Any:
    """The shadow twin's predictor: a nominal MuJoCo twin without a lidar (spider_sim/shadow_model.py)."""
    try:
        from spider_sim.shadow_model import ShadowModel
    except ImportError as exc:
        raise ConfigError(f"--shadow needs the MuJoCo twin on this machine ({exc}); run with --no-shadow") from exc
    return ShadowModel(description)


def shadow_diagnoser(description: Any) -> Any:
    """``window -> ranked [(label, p)]`` replaying fault hypotheses in the sim (spider_sim/diagnosis.py), or None when
    that module is not there (the twin then reports "diagnosis unavailable")."""
    try:
        from spider_sim.diagnosis import diagnose
    except ImportError:
        return None
    return lambda window: diagnose(description, window)


def evaluate_gait_settings_in_sim(*args: Any, **kwargs: Any) -> dict[str, Any]:
    """One repertoire evaluation in the twin (spider_sim.envs.gait_eval.evaluate_gait_settings): physics only, no lidar."""
    from spider_sim.envs.gait_eval import evaluate_gait_settings

    return evaluate_gait_settings(*args, **kwargs)


def step_sim_env() -> None:
    """One reset and step of spider/Walk-v0, so its compiled kernels are in numba's cache (the warm-up)."""
    import gymnasium as gym

    import spider_sim  # noqa: F401  (registers the envs)

    env = gym.make("spider/Walk-v0")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
