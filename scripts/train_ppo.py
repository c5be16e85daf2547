"""Train Stable-Baselines3 PPO on spider/Walk-v0 (CPU torch); saves the model, prints one JSON summary.

    .venv/bin/python scripts/train_ppo.py --timesteps 200000 --n-envs 2 --out runs/ppo
    .venv/bin/python scripts/train_ppo.py --env spider/GaitTune-v0 --timesteps 50000   # from the gait

Needs the [rl] extra (stable-baselines3, torch==2.13.0 CPU). The saved ``model.zip`` loads with
``PPO.load``; ``evaluate`` replays it deterministically, and ``evaluate_baseline`` runs the same
episodes (same seeds) without the policy, printed beside it: GaitTune-v0's zero action (the gait
alone), Walk-v0's neutral action (standing). Walk-v0 from scratch needs millions of steps to walk.
GaitTune-v0 starts from a walking gait; 50 000 steps with PPO's default exploration noise made it
worse (return 944 against the gait alone's 1179, 0.93 vs 0.98 m per 10 s episode), with
``--policy-kwargs '{"log_std_init": -2}'`` slightly better (1207, 1.03 m). docs/envs.md has the table.

Damage: ``--faults random-leg`` draws one single-leg fault per episode (a leg missing or a servo
limp; spider_sim/envs/fault_samplers.py) in training and evaluation, and on GaitTune-v0 also
evaluates ``fault_aware``: the fault-aware gait (``lost_legs="faulty"``, zero residuals), on the
same seeds and so the same faults. ``--eval-only`` evaluates without training (``--model`` a saved one).

    .venv/bin/python scripts/train_ppo.py --env spider/GaitTune-v0 --faults random-leg --steps 50000 \\
        --eval-episodes 10 --policy-kwargs '{"log_std_init": -2}' --out runs/ppo_faults
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


def make_env(env_id: str, seed: int | None = None, **kwargs: Any):
    """One monitored env; importable in subprocess workers (it registers the spider envs itself)."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor

    import spider_sim  # noqa: F401  (registers spider/Walk-v0, spider/GaitTune-v0)

    env = Monitor(gym.make(env_id, **kwargs))
    env.reset(seed=seed)
    return env


def train(
    out: Path,
    env_id: str = "spider/Walk-v0",
    total_timesteps: int = 100_000,
    n_envs: int = 2,
    n_steps: int = 1024,
    batch_size: int = 256,
    seed: int = 0,
    subprocess: bool = True,
    env_kwargs: dict[str, Any] | None = None,
    verbose: int = 0,
    policy_kwargs: dict[str, Any] | None = None,
) -> Path:
    """Train PPO and save it to ``out/model.zip``; returns the path."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    torch.set_num_threads(1)  # a small MLP: threads only fight the sims for the cores
    fns = [lambda i=i: make_env(env_id, seed + i, **(env_kwargs or {})) for i in range(n_envs)]
    venv = SubprocVecEnv(fns) if subprocess and n_envs > 1 else DummyVecEnv(fns)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=batch_size, seed=seed, device="cpu", verbose=verbose,
                policy_kwargs=policy_kwargs)
    model.learn(total_timesteps=total_timesteps)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "model.zip"
    model.save(path)
    venv.close()
    return path


def _rollouts(act, env_id: str, episodes: int, seed: int, max_steps: int, env_kwargs: dict[str, Any] | None) -> dict[str, Any]:
    """Run ``act(obs, env) -> action`` for ``episodes`` episodes (seeds seed, seed + 1, ...).

    Per episode: the return, the length, the distance along x (the target heading), the forward
    speed (that distance over the episode's duration), the heading drift |yaw change| [deg]
    (unwrapped step by step), whether it fell (terminated) and the faults it met.
    """
    env = make_env(env_id, seed, **(env_kwargs or {}))
    returns, lengths, distances, drifts, falls, faults = [], [], [], [], [], []
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k)
        x0, yaw, turn, total, n, fell = info["x_position"], info["yaw"], 0.0, 0.0, 0, False
        for n in range(1, max_steps + 1):
            obs, reward, terminated, truncated, info = env.step(act(obs, env))
            total += float(reward)
            turn += (info["yaw"] - yaw + np.pi) % (2 * np.pi) - np.pi
            yaw = info["yaw"]
            if terminated or truncated:
                fell = bool(terminated)
                break
        returns.append(total)
        lengths.append(n)
        distances.append(info["x_position"] - x0)
        drifts.append(abs(np.degrees(turn)))
        falls.append(fell)
        faults.append([str(f) for f in env.unwrapped.faults])
    dt = env.unwrapped.dt
    env.close()
    speeds = np.array(distances) / (np.array(lengths) * dt)
    return {
        "mean_return": float(np.mean(returns)),
        "mean_length": float(np.mean(lengths)),
        "mean_distance_m": float(np.mean(distances)),
        "mean_speed_mps": float(np.mean(speeds)),
        "mean_heading_drift_deg": float(np.mean(drifts)),
        "falls": int(sum(falls)),
        "returns": [round(r, 1) for r in returns],
        "distances_m": [round(d, 3) for d in distances],
        "speeds_mps": [round(float(v), 4) for v in speeds],
        "heading_drifts_deg": [round(float(d), 2) for d in drifts],
        "faults": faults,
    }


def evaluate(model_path: Path, env_id: str = "spider/Walk-v0", episodes: int = 2, seed: int = 100, max_steps: int = 1000,
             env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Deterministic replay: mean return, length, distance along the heading and speed, and per episode."""
    from stable_baselines3 import PPO

    model = PPO.load(model_path, device="cpu")
    return _rollouts(lambda obs, env: model.predict(obs, deterministic=True)[0], env_id, episodes, seed, max_steps, env_kwargs)


def evaluate_baseline(env_id: str = "spider/Walk-v0", episodes: int = 2, seed: int = 100, max_steps: int = 1000,
                      env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """The same episodes (same seeds) without a policy: GaitTune-v0's zero action is the gait alone;
    Walk-v0's neutral action holds the stance (it stands)."""

    def act(obs, env):
        neutral = getattr(env.unwrapped, "neutral_action", None)  # Walk-v0 has one; GaitTune-v0's is zero
        return np.zeros(env.action_space.shape, np.float32) if neutral is None else np.asarray(neutral, np.float32)

    return _rollouts(act, env_id, episodes, seed, max_steps, env_kwargs)


def evaluate_fault_aware(episodes: int = 2, seed: int = 100, max_steps: int = 1000,
                         env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """The fault-aware gait on the same episodes: GaitTune-v0 with ``lost_legs="faulty"`` (the engine folds the
    leg each episode's fault disables and walks the re-phased pattern of the legs left) and zero residuals."""
    return evaluate_baseline("spider/GaitTune-v0", episodes, seed, max_steps, {**(env_kwargs or {}), "lost_legs": "faulty"})


def main(argv: list[str] | None = None) -> int:
    from spider_sim.envs.fault_samplers import SAMPLERS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="spider/Walk-v0", help="spider/Walk-v0 or spider/GaitTune-v0")
    parser.add_argument("--timesteps", "--steps", type=int, default=100_000, help="training steps (all envs together)")
    parser.add_argument("--n-envs", type=int, default=2, help="parallel envs (subprocesses)")
    parser.add_argument("--n-steps", type=int, default=1024, help="PPO rollout length per env")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/ppo"))
    parser.add_argument("--eval-episodes", type=int, default=2)
    parser.add_argument("--eval-max-steps", type=int, default=1000, help="steps per evaluation episode at most")
    parser.add_argument("--env-kwargs", type=json.loads, default={}, metavar="JSON",
                        help='keyword arguments of the env, e.g. \'{"frame_skip": 10, "observation_parts": "robot"}\'')
    parser.add_argument("--policy-kwargs", type=json.loads, default=None, metavar="JSON",
                        help='PPO MlpPolicy keyword arguments, e.g. \'{"log_std_init": -2}\' (less exploration noise)')
    parser.add_argument("--faults", choices=sorted(SAMPLERS), default=None,
                        help="a fault sampler drawn at each reset, in training and evaluation (random-leg: one leg "
                             "missing or one servo limp); GaitTune-v0 then also evaluates the fault-aware gait")
    parser.add_argument("--eval-only", action="store_true",
                        help="no training: evaluate --model (if given) and the baselines on the evaluation episodes")
    parser.add_argument("--model", type=Path, default=None, help="with --eval-only: a saved model.zip to evaluate")
    args = parser.parse_args(argv)
    if args.model is not None and not args.eval_only:
        parser.error("--model goes with --eval-only (training saves its own model to --out)")
    if args.model is not None and not args.model.is_file():
        parser.error(f"--model {args.model}: no such file")
    env_kwargs = dict(args.env_kwargs)
    if args.faults:
        env_kwargs["faults"] = SAMPLERS[args.faults]
    summary: dict[str, Any] = {"env": args.env, "env_kwargs": args.env_kwargs, "faults": args.faults,
                               "policy_kwargs": args.policy_kwargs, "eval_episodes": args.eval_episodes, "eval_seeds": [
                                   100, 100 + args.eval_episodes - 1]}
    path = args.model
    if not args.eval_only:
        start = time.perf_counter()
        with contextlib.redirect_stdout(sys.stderr):  # SB3's progress tables: stdout keeps only the JSON summary
            path = train(args.out, args.env, args.timesteps, args.n_envs, args.n_steps, args.batch_size, args.seed,
                         env_kwargs=env_kwargs, verbose=1, policy_kwargs=args.policy_kwargs)
        seconds = time.perf_counter() - start
        summary.update({"timesteps": args.timesteps, "train_s": round(seconds, 1),
                        "train_steps_per_s": round(args.timesteps / seconds, 1)})
    if path is not None:
        summary["model"] = str(path)
        summary["policy"] = evaluate(path, args.env, args.eval_episodes, max_steps=args.eval_max_steps, env_kwargs=env_kwargs)
    summary["baseline"] = evaluate_baseline(args.env, args.eval_episodes, max_steps=args.eval_max_steps, env_kwargs=env_kwargs)
    if args.faults and "GaitTune" in args.env:
        summary["fault_aware"] = evaluate_fault_aware(args.eval_episodes, max_steps=args.eval_max_steps, env_kwargs=env_kwargs)
    for name in ("policy", "baseline", "fault_aware"):
        if name in summary:
            r = summary[name]
            print(f"{name:12s} return {r['mean_return']:.1f}, {r['mean_speed_mps']:.4f} m/s, heading drift "
                  f"{r['mean_heading_drift_deg']:.1f} deg/episode, {r['falls']} falls", file=sys.stderr)
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
