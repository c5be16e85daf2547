"""Gymnasium envs of the spider twin: spider/Walk-v0 (24 servo targets) and spider/GaitTune-v0 (gait residuals).

``import spider_sim`` registers both (``register_envs``); the env classes load MuJoCo on first use.
"""

from __future__ import annotations

from typing import Any

__all__ = ["register_envs", "WalkEnv", "GaitTuneEnv", "ENV_IDS"]

ENV_IDS = ("spider/Walk-v0", "spider/GaitTune-v0")
_ENTRY_POINTS = {
    "spider/Walk-v0": "spider_sim.envs.walk:WalkEnv",
    "spider/GaitTune-v0": "spider_sim.envs.gait_tune:GaitTuneEnv",
}
MAX_EPISODE_STEPS = 1000  # 10 s at the default frame_skip 5


def register_envs() -> None:
    """Register the spider envs with gymnasium (idempotent; imports no MuJoCo)."""
    import gymnasium

    for env_id, entry_point in _ENTRY_POINTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=MAX_EPISODE_STEPS)


def __getattr__(name: str) -> Any:
    if name == "WalkEnv":
        from spider_sim.envs.walk import WalkEnv

        return WalkEnv
    if name == "GaitTuneEnv":
        from spider_sim.envs.gait_tune import GaitTuneEnv

        return GaitTuneEnv
    raise AttributeError(f"module 'spider_sim.envs' has no attribute '{name}'")
