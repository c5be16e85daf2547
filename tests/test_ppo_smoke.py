"""scripts/train_ppo.py: PPO learns on spider/Walk-v0 for a few hundred steps, saves, loads and replays."""

import importlib.util
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

if os.environ.get("CI"):  # CI installs the [rl] extra: there a missing one fails, it does not skip
    import stable_baselines3  # noqa: F401
    import torch  # noqa: F401
else:
    pytest.importorskip("stable_baselines3", reason="the [rl] extra (stable-baselines3, torch) is not installed")
    pytest.importorskip("torch", reason="the [rl] extra (stable-baselines3, torch) is not installed")

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "train_ppo.py"


def _load_script():
    spec = importlib.util.spec_from_file_location("train_ppo_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_ppo_learns_a_few_hundred_steps_then_saves_and_loads(tmp_path):
    from stable_baselines3 import PPO

    script = _load_script()
    path = script.train(tmp_path, total_timesteps=256, n_envs=2, n_steps=128, batch_size=64, seed=3, subprocess=False)
    assert path.is_file()
    model = PPO.load(path, device="cpu")
    assert model.num_timesteps >= 256
    untrained = PPO("MlpPolicy", script.make_env("spider/Walk-v0", 3), seed=3, device="cpu")
    learned = dict(model.policy.state_dict())
    changed = [k for k, v in untrained.policy.state_dict().items() if not np.allclose(v.numpy(), learned[k].numpy())]
    assert changed  # gradient steps moved the weights away from the seed's initialisation
    env = script.make_env("spider/Walk-v0", 0)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (24,) and np.all(np.abs(action) <= 1.0)  # predict clips to the action space
    again, _ = PPO.load(path, device="cpu").predict(obs, deterministic=True)
    np.testing.assert_array_equal(action, again)
    summary = script.evaluate(path, episodes=1, max_steps=50)
    assert summary["mean_length"] > 0 and np.isfinite(summary["mean_return"])


def test_fault_aware_baseline_meets_the_same_random_faults_as_the_plain_gait(capsys):
    import json

    script = _load_script()
    code = script.main(["--env", "spider/GaitTune-v0", "--faults", "random-leg", "--eval-only", "--eval-episodes", "3",
                        "--eval-max-steps", "60"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    plain, aware = summary["baseline"], summary["fault_aware"]
    assert plain["faults"] == aware["faults"] and len(plain["faults"]) == 3  # seeds 100-102 draw the same damage
    assert all(len(f) == 1 for f in plain["faults"]) and len({f[0] for f in plain["faults"]}) > 1
    assert plain["mean_length"] == aware["mean_length"] == 60 and "policy" not in summary
    assert all(np.isfinite(v) for v in aware["speeds_mps"] + aware["heading_drifts_deg"])
