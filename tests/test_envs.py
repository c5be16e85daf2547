"""spider/Walk-v0 and spider/GaitTune-v0: Gymnasium invariants and behaviour measured in the twin."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; before gymnasium/mujoco are imported

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import spider_sim  # noqa: F401  (registers the envs)

ENV_IDS = ["spider/Walk-v0", "spider/GaitTune-v0"]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_passes_including_rendering(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=64, height=48)
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reward_equals_the_sum_of_its_terms(env_id):
    env = gym.make(env_id)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(30):
        _, reward, terminated, _, info = env.step(rng.uniform(-0.3, 0.3, env.action_space.shape).astype(np.float32))
        terms = [info["reward_forward"], info["reward_ctrl"], info["reward_energy"], info["reward_survive"]]
        assert reward == pytest.approx(sum(terms), abs=1e-12)
        assert info["reward_ctrl"] <= 0 and info["reward_energy"] <= 0 and info["power_w"] >= 0
        if terminated:
            break
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_resets_are_deterministic_for_a_seed(env_id):
    env = gym.make(env_id)
    actions = np.random.default_rng(5).uniform(-0.2, 0.2, (10,) + env.action_space.shape).astype(np.float32)

    def rollout(seed):
        obs, _ = env.reset(seed=seed)
        return np.concatenate([obs] + [env.step(a)[0] for a in actions])

    first, again, other = rollout(7), rollout(7), rollout(8)
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observation_layout_matches_observation_structure(env_id):
    env = gym.make(env_id)
    u = env.unwrapped
    obs, info = env.reset(seed=2)
    assert sum(u.observation_structure.values()) == obs.shape[0] == env.observation_space.shape[0]
    action = np.random.default_rng(1).uniform(-0.5, 0.5, env.action_space.shape).astype(np.float32)
    for _ in range(20):
        obs, _, _, _, info = env.step(action)
    part = {name: obs[s] for name, s in u.observation_slices().items()}
    robot = u.robot
    assert part["body_height"][0] == pytest.approx(info["z_position"])
    np.testing.assert_allclose(part["body_orientation"], robot.true_pose_3d()[1], atol=1e-12)
    np.testing.assert_array_equal(part["joint_positions"], robot.joint_positions().ravel())
    np.testing.assert_array_equal(part["joint_velocities"], robot.joint_velocities().ravel())
    np.testing.assert_array_equal(part["joint_targets"], robot.servo_targets().ravel())
    np.testing.assert_array_equal(part["foot_contacts"], robot.foot_contacts().astype(float))
    np.testing.assert_allclose(part["last_action"], action, atol=1e-7)
    assert {"x_position", "y_position", "x_velocity", "y_velocity", "heading_velocity"} <= set(info)
    if env_id == "spider/GaitTune-v0":
        assert info["gait_mode"] == "walk"
        np.testing.assert_array_equal(part["gait_stance"], u.engine.in_stance.astype(float))
        assert part["gait_params"][0] == pytest.approx(info["cycle_time_s"])
    env.close()


def test_joint_targets_are_quantised_and_latch_only_at_50_hz_pwm_periods():
    env = gym.make("spider/Walk-v0")  # frame_skip 5: one step = 10 ms = half a PWM period
    u = env.unwrapped
    env.reset(seed=0)
    part = u.observation_slices()["joint_targets"]
    bent = u.neutral_action.copy()
    bent[1::3] += 0.2  # every femur up
    obs1 = env.step(u.neutral_action)[0]  # t = 0: a period starts, neutral latches
    obs2 = env.step(bent)[0]  # t = 10 ms: mid-period, nothing latches
    obs3 = env.step(bent)[0]  # t = 20 ms: the next period latches the bent pose
    np.testing.assert_array_equal(obs1[part], obs2[part])
    servo = u.robot.servo
    target = obs3[part].reshape(8, 3)
    np.testing.assert_allclose(servo.ticks_to_joints(servo.joints_to_ticks(target)), target, atol=1e-12)  # on the tick grid
    np.testing.assert_allclose(target, u.action_to_joints(bent), atol=servo.tick_resolution_rad().max())
    env.close()


def test_out_of_limit_residual_targets_are_clamped_by_the_servo_layer():
    env = gym.make("spider/GaitTune-v0", action_mode="joints", joint_residual_range_rad=1.5)
    u = env.unwrapped
    env.reset(seed=0)
    obs, _, _, _, info = env.step(np.ones(24, np.float32))  # coxa 1.5 rad: past its 50 deg limit
    assert info["clamped_joints"] > 0
    targets = obs[u.observation_slices()["joint_targets"]].reshape(8, 3)
    tick = u.robot.servo.tick_resolution_rad()
    assert np.all(targets <= u.desc.joint_upper_rad + tick) and np.all(targets >= u.desc.joint_lower_rad - tick)
    env.close()


def test_a_flipped_spider_terminates_without_survival_reward():
    env = gym.make("spider/Walk-v0")
    u = env.unwrapped
    env.reset(seed=0)
    r = u.ids.root_qpos
    u.data.qpos[r + 2] = 0.2
    u.data.qpos[r + 3 : r + 7] = [0.0, 1.0, 0.0, 0.0]  # upside down
    _, _, terminated, truncated, info = env.step(u.neutral_action)
    assert terminated and not truncated and info["reward_survive"] == 0.0
    env.close()


def test_episodes_are_truncated_by_the_time_limit():
    env = gym.make("spider/Walk-v0", max_episode_steps=3)
    env.reset(seed=0)
    flags = [env.step(env.unwrapped.neutral_action)[3] for _ in range(3)]
    assert flags == [False, False, True]
    assert gym.spec("spider/Walk-v0").max_episode_steps == 1000
    env.close()


def test_zero_residual_gait_tune_episode_walks_forward():
    env = gym.make("spider/GaitTune-v0", command_vx_mps=0.1)
    _, info = env.reset(seed=0)
    x0 = info["x_position"]
    zero = np.zeros(env.action_space.shape, np.float32)
    for _ in range(300):  # 3 s
        _, _, terminated, _, info = env.step(zero)
        assert not terminated
    assert info["x_position"] - x0 > 0.18  # commanded 0.3 m in 3 s, after a 0.2 s speed-up
    assert abs(info["y_position"]) < 0.05 and abs(info["yaw"]) < 0.1
    env.close()


def test_async_vector_env_with_two_workers_steps_and_resets():
    envs = gym.make_vec("spider/Walk-v0", num_envs=2, vectorization_mode="async")
    obs, info = envs.reset(seed=[3, 4])
    assert obs.shape == (2, 115) and not np.allclose(obs[0], obs[1])
    single = gym.make("spider/Walk-v0").unwrapped
    neutral = np.tile(single.neutral_action, (2, 1)).astype(np.float32)
    for _ in range(5):
        obs, reward, terminated, truncated, info = envs.step(neutral)
    assert obs.shape == (2, 115) and reward.shape == (2,) and not terminated.any()
    assert np.all(np.abs(info["z_position"] - single.desc.stance_body_height_m) < 0.02)  # both stand
    obs2, _ = envs.reset(seed=[3, 4])
    np.testing.assert_array_equal(obs2, envs.reset(seed=[3, 4])[0])
    envs.close()


@pytest.mark.parametrize("mode,shape", [("rgb_array", (72, 96, 3)), ("depth_array", (72, 96))])
def test_render_returns_an_image_of_the_configured_size(mode, shape):
    env = gym.make("spider/Walk-v0", render_mode=mode, width=96, height=72)
    env.reset(seed=0)
    image = env.render()
    assert image.shape == shape
    assert image.std() > 0  # not blank: the spider and the floor are in view
    env.close()


def test_choosing_another_pattern_takes_that_patterns_timing_not_the_yamls():
    from gait.phase import PATTERNS

    ripple = PATTERNS["ripple"]
    u = gym.make("spider/GaitTune-v0", pattern="ripple").unwrapped
    assert u.base_params.pattern == "ripple" and u.base_params.cycle("ripple") == (ripple.cycle_time_s, ripple.duty_factor)
    assert u.base_params.cycle("tetrapod") == (0.8, 0.5)  # models/spider.yaml's gait: section
    v = gym.make("spider/GaitTune-v0", pattern="wave", cycle_time_s=1.2, step_height_m=0.03).unwrapped
    assert v.base_params.cycle("wave") == (1.2, PATTERNS["wave"].duty_factor) and v.base_params.step_height_m == 0.03


def test_parameter_residuals_retime_the_gait_and_move_the_posture():
    env = gym.make("spider/GaitTune-v0", action_mode="params")
    u = env.unwrapped
    env.reset(seed=0)
    a = np.zeros(6, np.float32)
    a[0], a[3] = -1.0, -1.0  # cycle time 0.8 - 0.3 s, body 3 cm lower
    phase0 = u.engine.phi
    for _ in range(50):
        obs, _, terminated, _, info = env.step(a)
        assert not terminated
    assert info["cycle_time_s"] == pytest.approx(0.5)
    assert (u.engine.phi - phase0) % 1.0 == pytest.approx((50 * u.dt / 0.5) % 1.0, abs=1e-6)
    assert obs[u.observation_slices()["gait_params"]][3] == pytest.approx(u.desc.stance_body_height_m - 0.03)
    assert info["z_position"] < u.desc.stance_body_height_m - 0.015  # the body really went down
    env.close()


def test_a_diverged_simulation_terminates_even_after_mujoco_resets_its_state():
    env = gym.make("spider/Walk-v0")
    u = env.unwrapped
    env.reset(seed=0)
    u.data.qvel[u.ids.root_dof] = np.nan  # MuJoCo warns (bad qvel) and resets the data to qpos0
    _, reward, terminated, _, info = env.step(u.neutral_action)
    assert terminated and info["reward_survive"] == 0.0 and np.isfinite(reward)
    obs, _ = env.reset(seed=0)  # a reset clears the warning: healthy again
    assert not env.step(u.neutral_action)[2]
    env.close()


@pytest.mark.parametrize("env_id,parts,size", [
    ("spider/Walk-v0", "robot", 48),
    ("spider/GaitTune-v0", "robot", 24 + 30 + 40),
    ("spider/Walk-v0", ["foot_contacts", "body_height"], 9),
])
def test_observation_parts_select_slices_of_the_full_observation(env_id, parts, size):
    full_env, part_env = gym.make(env_id), gym.make(env_id, observation_parts=parts)
    full, _ = full_env.reset(seed=4)
    part, _ = part_env.reset(seed=4)
    assert part.shape == (size,) == part_env.observation_space.shape
    full_slices = full_env.unwrapped.observation_slices()
    for name, s in part_env.unwrapped.observation_slices().items():
        np.testing.assert_array_equal(part[s], full[full_slices[name]])
    with pytest.raises(Exception, match="valid: body_height"):
        gym.make(env_id, observation_parts=["joint_angles"])


def test_with_frame_skip_10_every_action_latches():
    env = gym.make("spider/Walk-v0", frame_skip=10)  # one step = one 20 ms PWM period
    u = env.unwrapped
    env.reset(seed=0)
    part = u.observation_slices()["joint_targets"]
    tick = u.robot.servo.tick_resolution_rad().max()
    for k in range(3):
        a = u.neutral_action.copy()
        a[1::3] += 0.1 * (k + 1)
        obs = env.step(a)[0]
        np.testing.assert_allclose(obs[part], u.action_to_joints(a).ravel(), atol=tick)
    assert u.dt == pytest.approx(0.02) and u.metadata["render_fps"] == 50
    env.close()


def test_human_rendering_without_a_display_is_refused_with_a_clear_error(monkeypatch):
    from spider.errors import ConfigError

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ConfigError, match="rgb_array"):
        gym.make("spider/Walk-v0", render_mode="human")
    assert "human" not in gym.make("spider/Walk-v0").unwrapped.metadata["render_modes"]


def _margin_from_gait_stability(u):
    """The twin's margin recomputed independently: gait.stability over SimRobot's contacts, foot sites and CoM."""
    import mujoco

    from gait.stability import stability_margin

    d = u.data
    mujoco.mj_comPos(u.model, d)  # subtree_com for the current poses
    feet = u.robot.foot_sites()[u.robot.foot_contacts(), :2]
    return stability_margin(d.subtree_com[u.ids.body, :2], feet)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_random_single_leg_fault_sampler_resets_steps_and_reports_the_stability_margin(env_id):
    from spider_sim.envs.fault_samplers import random_leg_fault

    kwargs = {"lost_legs": "faulty"} if env_id == "spider/GaitTune-v0" else {}
    env = gym.make(env_id, faults=random_leg_fault, **kwargs)
    u = env.unwrapped
    drawn = set()
    for seed in (1, 2, 3, 4):
        _, info = env.reset(seed=seed)
        assert len(info["faults"]) == 1 and np.isfinite(info["stability_margin_m"])
        drawn.add(info["faults"][0])
        action = u.neutral_action if env_id == "spider/Walk-v0" else np.zeros(env.action_space.shape, np.float32)
        for _ in range(40):
            _, _, terminated, _, info = env.step(action)
            assert not terminated
        assert info["contact_stability_margin_m"] == pytest.approx(_margin_from_gait_stability(u), abs=1e-9)
        if env_id == "spider/Walk-v0":
            assert info["stability_margin_m"] == info["contact_stability_margin_m"] > 0.1  # standing on 7 or 8 feet
        else:  # the engine's margin: its planned support polygon of the legs left, positive while walking
            assert info["stability_margin_m"] == pytest.approx(u.engine.stability_margin_m) and info["stability_margin_m"] > 0
            assert u.engine.lost_legs == (u.desc.leg_names.index(u.faults[-1].leg),)
    assert len(drawn) > 1  # different seeds, different damage
    env.close()


def test_the_margin_goes_negative_when_the_feet_under_the_com_leave_the_floor():
    env = gym.make("spider/Walk-v0")
    u = env.unwrapped
    env.reset(seed=0)
    standing = [env.step(u.neutral_action)[4]["stability_margin_m"] for _ in range(20)]
    lifted = u.neutral_action.copy()
    for leg in range(8):
        if leg not in (0, 4):  # only L1 and R1 (the front pair) stay down: the CoM is behind their line
            lifted[3 * leg + 1] = 1.0
    margins = [env.step(lifted)[4]["stability_margin_m"] for _ in range(15)]
    assert standing[-1] > 0.1 and min(margins) < 0.0
    env.close()


def test_the_compiled_margin_equals_gait_stability_on_random_and_degenerate_feet():
    from gait.stability import stability_margin
    from spider_sim.envs.support import hull_margin

    rng = np.random.default_rng(0)
    for trial in range(3000):
        feet = rng.uniform(-0.2, 0.2, (int(rng.integers(0, 9)), 2))
        if trial % 5 == 0 and len(feet) >= 2:
            feet[:, 1] = 0.5 * feet[:, 0]  # all on one line
        if trial % 7 == 0 and len(feet) >= 2:
            feet[1] = feet[0]  # a repeated point
        if trial % 11 == 0:
            feet = np.round(feet, 2)  # ties in x
        com = rng.uniform(-0.3, 0.3, 2)
        want = stability_margin(com, feet)
        got = hull_margin(float(com[0]), float(com[1]), feet)
        assert got == want if np.isinf(want) else got == pytest.approx(want, abs=1e-12)
