"""dm_control entry point for the spider twin: walker + arena + task apart, as dm_control's locomotion.

    from spider_sim.dm import load
    env = load("walk", random_state=0)          # a dm_env.Environment (dm_control composer)
    ts = env.reset(); ts = env.step(env.action_spec().generate_value())

walker.py (the spider's MJCF, actions = 24 joint targets [rad] through the servo layer), arena.py
(floor, or a world's walls), task.py (walk along a heading), suite.py (``load``). docs/envs.md.
"""

from spider_sim.dm.suite import ALL_TASKS, load

__all__ = ["ALL_TASKS", "load"]
