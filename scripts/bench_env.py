"""Benchmark the spider envs against Gymnasium's Ant-v5 in the same run; prints one JSON object.

    .venv/bin/python scripts/bench_env.py [--steps 3000] [--repeats 5]

Keys: ``env_steps_per_s`` (spider/Walk-v0, one env, frame_skip 5 = 10 ms of sim per step, random
actions, resets on episode end, through gymnasium.make's wrappers), ``vec_env_steps_per_s`` (total
of an async vector env with 2 workers), ``gait_tune_steps_per_s`` (spider/GaitTune-v0 zero
residuals: the gait engine's cost included), ``ant_v5_steps_per_s`` (Ant-v5 the same way),
``walk_vs_ant`` (ratio), ``vec_env_1_worker_steps_per_s`` (the same async env with one worker:
its inter-process overhead, the base of the 2-worker speed-up), ``ant_v5_vec_env_steps_per_s``
(Ant-v5 in the same 2-worker async env: how far this machine lets any env scale), and the machine (cores, load average at the start: the numbers are
noisy by 15-50% on a shared 2-core machine). ``walk_vs_ant`` is the median over ``--repeats``
interleaved pairs (Walk-v0 then Ant-v5, ``--steps`` each, the same two envs throughout), with
``walk_vs_ant_min``/``_max`` and every pair's ratio in ``walk_vs_ant_runs``: the machine's load
changes within seconds, and a pair measured back to back shares it. ``walk_vs_ant_cpu`` (and its
``_min``, ``_max``, ``_runs``) is the same ratio of steps per CPU second of the stepping thread
(``time.thread_time``): time the scheduler gives other processes drops out of it, which on a
machine at load 20 moves a wall-clock pair by a factor of two either way.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np

import spider_sim  # noqa: F401  (registers the spider envs)


def make_stepper(env_id: str, steps: int, zero_action: bool = False, **kwargs):
    """One env and its fixed action sequence (random or zero); returns (env, run) where ``run()`` gives
    (steps per wall second, steps per CPU second of this thread) of one pass over the actions
    (resetting at episode end)."""
    env = gym.make(env_id, **kwargs)
    env.action_space.seed(0)
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, env.action_space.dtype)
    actions = [zero if zero_action else env.action_space.sample() for _ in range(steps)]

    def run(batch=actions) -> tuple[float, float]:
        start, cpu = time.perf_counter(), time.thread_time()
        for a in batch:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return len(batch) / (time.perf_counter() - start), len(batch) / (time.thread_time() - cpu)

    run(actions[:50])  # warm up
    return env, run


def single_env_rate(env_id: str, steps: int, zero_action: bool = False, **kwargs) -> float:
    """Env steps per wall second of one env (random or zero actions, reset at episode end)."""
    env, run = make_stepper(env_id, steps, zero_action, **kwargs)
    rate = run()[0]
    env.close()
    return rate


def interleaved_ratio(steps: int, repeats: int) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """Walk-v0 and Ant-v5 (wall, CPU) rates measured in ``repeats`` back-to-back pairs."""
    walk_env, walk = make_stepper("spider/Walk-v0", steps)
    ant_env, ant = make_stepper("Ant-v5", steps)
    walks, ants = [], []
    for _ in range(repeats):
        walks.append(walk())
        ants.append(ant())
    walk_env.close()
    ant_env.close()
    return walks, ants


def vec_env_rate(env_id: str, steps: int, num_envs: int = 2) -> float:
    """Total env steps per wall second of an async vector env (autoreset)."""
    envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="async")
    envs.action_space.seed(0)
    envs.reset(seed=0)
    for _ in range(20):
        envs.step(envs.action_space.sample())
    n = steps // num_envs
    actions = [envs.action_space.sample() for _ in range(n)]
    start = time.perf_counter()
    for a in actions:
        envs.step(a)
    rate = n * num_envs / (time.perf_counter() - start)
    envs.close()
    return rate


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="env steps per measurement")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved Walk-v0 / Ant-v5 pairs")
    args = parser.parse_args(argv)
    load = os.getloadavg()[0]
    print(f"load average {load:.2f}; spider/Walk-v0 and Ant-v5, {args.repeats} interleaved pairs ...", file=sys.stderr)
    walks, ants = interleaved_ratio(args.steps, args.repeats)
    ratios = [w[0] / a[0] for w, a in zip(walks, ants)]
    cpu_ratios = [w[1] / a[1] for w, a in zip(walks, ants)]
    walk, ant = float(np.median([w[0] for w in walks])), float(np.median([a[0] for a in ants]))
    walk_fs10 = single_env_rate("spider/Walk-v0", args.steps // 2, frame_skip=10)
    print("spider/GaitTune-v0 ...", file=sys.stderr)
    tune = single_env_rate("spider/GaitTune-v0", args.steps, zero_action=True)
    print("async vector env, 2 workers ...", file=sys.stderr)
    vec = vec_env_rate("spider/Walk-v0", 2 * args.steps)
    vec1 = vec_env_rate("spider/Walk-v0", args.steps, num_envs=1)
    ant_vec = vec_env_rate("Ant-v5", 2 * args.steps)
    result = {
        "env_steps_per_s": round(walk, 1),
        "vec_env_steps_per_s": round(vec, 1),
        "vec_env_workers": 2,
        "vec_speedup": round(vec / walk, 2),
        "vec_env_1_worker_steps_per_s": round(vec1, 1),
        "ant_v5_steps_per_s": round(ant, 1),
        "walk_vs_ant": round(float(np.median(ratios)), 3),
        "walk_vs_ant_min": round(min(ratios), 3),
        "walk_vs_ant_max": round(max(ratios), 3),
        "walk_vs_ant_runs": [round(r, 3) for r in ratios],
        "walk_vs_ant_cpu": round(float(np.median(cpu_ratios)), 3),
        "walk_vs_ant_cpu_min": round(min(cpu_ratios), 3),
        "walk_vs_ant_cpu_max": round(max(cpu_ratios), 3),
        "walk_vs_ant_cpu_runs": [round(r, 3) for r in cpu_ratios],
        "ant_v5_vec_env_steps_per_s": round(ant_vec, 1),
        "env_steps_per_s_frame_skip_10": round(walk_fs10, 1),
        "gait_tune_steps_per_s": round(tune, 1),
        "frame_skip": 5,
        "sim_s_per_step": 0.01,
        "steps": args.steps,
        "repeats": args.repeats,
        "cpu_count": os.cpu_count(),
        "load_average_1min_at_start": round(load, 2),
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
