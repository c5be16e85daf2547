"""spider_sim.dm: the dm_control composer task passes dm_env's own conformance checks, and the gait walks it."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

from gait.commands import Walk
from gait.engine import GaitEngine
from gait.params import gait_params_from
from spider.errors import ConfigError, JointTargetError
from spider_sim.dm import load


class SpiderWalkConformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
    """dm_env.test_utils: reset/step contract, specs of every observation, reward and discount."""

    def make_object_under_test(self):
        return load("walk", time_limit_s=0.1, random_state=0)  # 5 control steps: the episode end is checked too

    def make_action_sequence(self):
        spec = self.environment.action_spec()
        rng = np.random.default_rng(0)
        for _ in range(12):  # two episodes and more: random targets within the joint limits
            yield rng.uniform(spec.minimum, spec.maximum).astype(spec.dtype)


def _gait(desc):
    p = gait_params_from(dict(desc.gait_defaults), desc.stance_foot_radius_m, desc.stance_body_height_m, desc.foot_radius_m)
    engine = GaitEngine(desc.geometry(), p)
    engine.step(Walk(0.1, 0.0, 0.0), 0.0)
    return engine


def test_a_gait_driven_episode_walks_forward_and_earns_reward():
    env = load("walk", random_state=1)
    walker = env.task.walker
    engine = _gait(walker.desc)
    ts = env.reset()
    x0 = env.physics.bind(walker.root_body).xpos.copy()
    total = 0.0
    for _ in range(150):  # 3 s of 20 ms control steps at 0.1 m/s
        ts = env.step(engine.step(None, env.control_timestep()).ravel())
        assert not ts.last() and ts.discount == 1.0
        total += ts.reward
    moved = env.physics.bind(walker.root_body).xpos - x0
    assert moved[0] > 0.2 and abs(moved[1]) < 0.05  # commanded 0.3 m, after a 0.2 s speed-up
    assert total > 0.5 * 150 * (0.2 / 0.3)  # reward 1 at the target speed, 0 standing
    assert walker.clamp_events == 0


def test_standing_still_earns_nothing_and_a_fall_ends_the_episode_with_discount_zero():
    env = load("walk", random_state=0)
    walker = env.task.walker
    env.reset()
    for _ in range(10):
        ts = env.step(walker.q_neutral.ravel())
    assert ts.reward == pytest.approx(0.0, abs=0.05) and ts.discount == 1.0
    lifted = walker.q_neutral.copy()
    lifted[:, 1] = walker.desc.joint_upper_rad[:, 1]  # every femur up: the body drops onto the floor
    for _ in range(100):
        ts = env.step(lifted.ravel())
        if ts.last():
            break
    assert ts.last() and ts.discount == 0.0


def test_actions_go_through_the_servo_layer_clamped_quantised_and_validated():
    env = load("walk", random_state=0)
    walker = env.task.walker
    env.reset()
    q = walker.q_neutral.copy()
    q[0, 0] = 3.0  # beyond the L1 coxa limit
    env.step(q.ravel())
    held = env.physics.bind(walker.actuators).ctrl.reshape(8, 3)
    assert held[0, 0] <= walker.desc.joint_upper_rad[0, 0] and walker.clamp_events == 1
    step = walker.servo.tick_resolution_rad()
    assert np.all(np.abs(held - np.clip(q, walker.desc.joint_lower_rad, walker.desc.joint_upper_rad)) <= step)
    assert np.any(held[1:] != walker.q_neutral[1:])  # quantised to PCA9685 ticks, not passed through
    bad = walker.q_neutral.ravel().copy()
    bad[5] = np.nan
    with pytest.raises(JointTargetError):
        env.step(bad)
    np.testing.assert_array_equal(env.physics.bind(walker.actuators).ctrl.reshape(8, 3), held)  # nothing changed


def test_a_world_arena_has_the_worlds_walls_and_spawn_and_unknown_tasks_are_refused():
    env = load("walk", world="room", random_state=0)
    ts = env.reset()
    from spider_sim.worlds.world import load_world

    spawn = load_world("room").spawn
    np.testing.assert_allclose(env.physics.bind(env.task.walker.root_body).xpos[:2], spawn[:2], atol=1e-6)
    assert env.physics.model.ngeom > load("walk").physics.model.ngeom  # walls besides the floor
    assert ts.observation["spider/foot_contacts"].shape == (8,)
    with pytest.raises(ConfigError, match="walk"):
        load("run")
    with pytest.raises(ConfigError, match="target_speed_mps"):
        load("walk", target_speed_mps=0.0)


def test_the_stability_margin_is_observed_and_shrinks_when_a_leg_is_missing():
    def standing_margin(faults):
        env = load("walk", random_state=0, faults=faults)
        env.reset()
        for _ in range(20):
            ts = env.step(env.task.walker.q_neutral.ravel())
        return float(ts.observation["spider/stability_margin"][0])

    intact, without_l1 = standing_margin(None), standing_margin([{"leg": "L1", "kind": "missing"}])
    assert intact > 0.15  # the CoM near the centre of the eight feet
    assert 0.0 < without_l1 < intact - 0.03  # the front-left corner of the polygon is gone
