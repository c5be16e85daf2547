"""spider/GaitTune-v0: a held parameter residual is a residual around the base value, not an increment."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest

import spider_sim  # noqa: F401  (registers the envs)


def test_held_parameter_residuals_stay_residuals_around_the_base_values():
    """Every parameter residual nonzero and held for 200 steps: the effective values must not drift (they did:
    the step height went 0.05 -> 0.06 -> 0.07 m because the engine's params were the env's base_params)."""
    env = gym.make("spider/GaitTune-v0", action_mode="params")
    u = env.unwrapped
    env.reset(seed=0)
    base = u._nominal().copy()
    a = np.array([0.5, -0.5, 0.5, -0.5, 0.3, -0.3], np.float32)
    want = base + a * u._param_scale
    sl = u.observation_slices()["gait_params"]
    for _ in range(200):
        obs, _, terminated, truncated, info = env.step(a)
        assert not (terminated or truncated)
        np.testing.assert_allclose(obs[sl], want, atol=1e-9)
        assert u.engine.params.step_height_m == pytest.approx(want[2])
        assert (info["cycle_time_s"], info["duty_factor"], info["step_height_m"]) == pytest.approx(tuple(want[:3]))
    np.testing.assert_allclose(u._nominal(), base)  # the base itself is untouched
    env.close()
