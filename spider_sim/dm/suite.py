"""Suite-style entry point: ``load("walk")`` -> a dm_env environment (dm_control composer)."""

from __future__ import annotations

from typing import Any

from dm_control import composer

from spider.errors import ConfigError
from spider_sim.dm.arena import SpiderArena
from spider_sim.dm.task import Walk
from spider_sim.dm.walker import SpiderWalker

DEFAULT_TIME_LIMIT_S = 10.0
ALL_TASKS = ("walk",)


def walk(time_limit_s: float = DEFAULT_TIME_LIMIT_S, random_state: Any = None, world: Any = None, description: Any = None,
         faults: Any = None, environment_kwargs: dict[str, Any] | None = None, **task_kwargs: Any) -> composer.Environment:
    """The spider walking +x at 0.1 m/s on a flat floor (or in ``world``), 10 s episodes; ``faults`` as the gym envs'
    (a list as in the description's ``faults:``, or a sampler ``rng -> list`` drawn each episode)."""
    task = Walk(SpiderWalker(description=description, faults=faults), SpiderArena(world=world), **task_kwargs)
    return composer.Environment(task, time_limit=time_limit_s, random_state=random_state,
                                strip_singleton_obs_buffer_dim=True, **(environment_kwargs or {}))


def load(task_name: str, task_kwargs: dict[str, Any] | None = None, environment_kwargs: dict[str, Any] | None = None,
         **kwargs: Any) -> composer.Environment:
    """Like ``dm_control.suite.load(domain, task)`` for the one domain here: ``load("walk", random_state=0)``.

    ``task_kwargs`` (or keyword arguments) go to the task builder: ``time_limit_s``, ``random_state``,
    ``world``, ``description``, ``faults``, ``target_speed_mps``, ``heading_rad``, ``healthy_z_range``, ``max_tilt_rad``.
    """
    builders = {"walk": walk}
    if task_name not in builders:
        raise ConfigError(f"unknown spider dm_control task '{task_name}'; choose one of: {', '.join(ALL_TASKS)}")
    return builders[task_name](environment_kwargs=environment_kwargs, **{**(task_kwargs or {}), **kwargs})
