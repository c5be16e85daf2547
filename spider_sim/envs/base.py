"""The part both spider envs share: the twin (SimRobot), observation, reward terms, episode end, rendering.

The task (what an action means) lives in the subclasses (walk.py, gait_tune.py); this class owns
the twin (dm_control's split: the SimRobot is the robot in its arena, the env is the task). Joint
targets take the robot's own path, ``SimRobot.command_joints``: ``spider.robot.servo.ServoLayer``
validates, clamps to the joint limits and quantises to PCA9685 ticks, the target latches at the
start of the next 50 Hz PWM period, and the MJCF's ``pid`` servos limit speed (slewmax) and torque
(forcerange). So a target sequence means the same here as on the robot. The twin is an
``EnvTwin`` (twin.py: a SimRobot that runs an env step's physics in one compiled call) and the
state is read back in one more (readout.py); tests/test_env_step_values.py pins the numbers.

``faults=`` damages the twin per episode, at reset, on top of the description's own faults: a
list as in the description's ``faults:`` section, or a sampler ``rng -> list`` called with the
env's ``np_random`` at each reset (domain randomisation over damage, seeded by ``reset(seed=)``).
They are switched on in the compiled model (SimRobot.reset(faults=), spider_sim/faults.py), so
the model, the renderer and the spaces stay the same across episodes; ``env.unwrapped.faults``
and the reset ``info["faults"]`` name the faults acting this episode.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Callable, Sequence

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from spider.robot.description import RobotDescription, load_description, neutral_joints
from spider.errors import ConfigError
from spider.robot.faults import Fault, parse_faults
from spider_sim.envs.observation import BASE_STRUCTURE, ObservationLayout, select_parts
from spider_sim.envs.reward import RewardWeights, heading_velocity, healthy, reward_terms
from spider_sim.envs.readout import TwinReadout
from spider_sim.envs.support import mass_weights, robot_bodies
from spider_sim.envs.twin import EnvTwin

# faults=: entries as in the description's faults: section (or Faults), or a sampler rng -> such a list
FaultsArg = Sequence[Any] | Callable[[np.random.Generator], Sequence[Any]] | None
DEFAULT_CAMERA_CONFIG = {"distance": 0.9, "elevation": -25.0, "azimuth": 135.0}
RENDER_MODES = ["human", "rgb_array", "depth_array"]


def quat_rpy(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] (ZYX Euler angles) of a unit quaternion: SimRobot.body_rpy on plain floats."""
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(min(1.0, max(-1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def has_display() -> bool:
    """True when a window can be opened (render_mode "human")."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class SpiderEnv(gym.Env):
    """Base of spider/Walk-v0 and spider/GaitTune-v0 (their docstrings are the spec)."""

    metadata = {"render_modes": RENDER_MODES, "render_fps": 100}
    action_dim: int = 24

    def __init__(
        self,
        description: str | Path | RobotDescription | None = None,
        world: Any = None,
        frame_skip: int = 5,
        target_heading_rad: float = 0.0,
        forward_reward_weight: float = 10.0,
        ctrl_cost_weight: float = 0.02,
        energy_cost_weight: float = 0.05,
        healthy_reward: float = 0.5,
        terminate_when_unhealthy: bool = True,
        healthy_z_range: tuple[float, float] = (0.05, 0.30),
        max_tilt_rad: float = 1.0,
        reset_noise_scale: float = 0.01,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera_id: int | None = None,
        camera_name: str | None = None,
        default_camera_config: dict[str, Any] | None = None,
        observation_parts: str | tuple[str, ...] | list[str] | None = None,
        faults: FaultsArg = None,
    ):
        if int(frame_skip) < 1:
            raise ConfigError(f"frame_skip must be >= 1, got {frame_skip}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ConfigError(f"unknown render_mode '{render_mode}'; choose one of: {', '.join(RENDER_MODES)}")
        if render_mode == "human" and not has_display():
            raise ConfigError("render_mode 'human' needs a display; headless, use 'rgb_array' or 'depth_array' with MUJOCO_GL=egl")
        desc = description if isinstance(description, RobotDescription) else load_description(description)
        if faults is not None and not callable(faults):  # a bad list fails at make(), not at the first reset
            faults = parse_faults(faults, desc.joint_limits_deg(), existing=desc.faults)
        self._faults_arg = faults
        self.faults: tuple[Fault, ...] = desc.faults  # acting this episode (the description's, then the episode's)
        self.robot = EnvTwin(world=world, description=desc)
        self.desc, self.model, self.data, self.ids = desc, self.robot.model, self.robot.data, self.robot.ids
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, int(width))
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, int(height))
        self.frame_skip = int(frame_skip)
        self.target_heading_rad = float(target_heading_rad)
        self.weights = RewardWeights(forward_reward_weight, ctrl_cost_weight, energy_cost_weight, healthy_reward)
        self._terminate_when_unhealthy = bool(terminate_when_unhealthy)
        self._healthy_z_range = (float(healthy_z_range[0]), float(healthy_z_range[1]))
        self._max_tilt_rad = float(max_tilt_rad)
        self._reset_noise_scale = float(reset_noise_scale)
        self.q_neutral = neutral_joints(desc)  # (8, 3) [rad]
        self._dof = self.ids.joint_dof.ravel()  # (24,)
        if self.model.nu != 24:
            raise ConfigError(f"the scene must have exactly the 24 servo actuators, found {self.model.nu}")
        self._step_s = float(self.model.opt.timestep)
        self._last_action = np.zeros(self.action_dim)
        # Headless, "human" is left out of this instance's modes (GLFW would abort the process).
        modes = RENDER_MODES if has_display() else [m for m in RENDER_MODES if m != "human"]
        self.metadata = {**self.metadata, "render_modes": modes, "render_fps": int(round(1.0 / self.dt))}
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

        cam = dict(DEFAULT_CAMERA_CONFIG if default_camera_config is None else default_camera_config)
        self._track_body = camera_id is None and camera_name is None  # free camera kept on the body
        self.mujoco_renderer = MujocoRenderer(self.model, self.data, cam, self.width, self.height, 1000, camera_id, camera_name)
        full = {**BASE_STRUCTURE, "last_action": self.action_dim, **self._task_structure()}
        self.observation_structure, self._obs_index = select_parts(full, observation_parts)
        self._layout = ObservationLayout(full, self.ids)
        n_obs = sum(self.observation_structure.values())
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (self.action_dim,), np.float32)
        self._bodies = robot_bodies(self.model, self.ids.body)  # the spider's bodies: its CoM
        self._mass_weights = mass_weights(self.model, self._bodies)
        self._readout = TwinReadout(self, self._layout)  # base observation, health and contact margin in one call
        self._margin = float("nan")  # the twin's contact stability margin now [m]

    # -- what the task defines ----------------------------------------------------------------
    def _targets(self, action: np.ndarray) -> np.ndarray:
        """Joint targets (8, 3) [rad] for an action clipped to [-1, 1]."""
        raise NotImplementedError

    def _task_reset(self) -> np.ndarray:
        """Reset the task's state; returns the "last action" of the first step."""
        return np.zeros(self.action_dim)

    def _task_structure(self) -> dict[str, int]:
        return {}

    def _task_observation(self, out: np.ndarray) -> None:
        """Write the task's observation parts into ``out`` (their concatenation, in structure order)."""

    def _task_info(self) -> dict[str, Any]:
        return {}

    # -- physics and state --------------------------------------------------------------------
    @property
    def dt(self) -> float:
        """Duration of one env step [s]: 2 ms physics step * frame_skip."""
        return self._step_s * self.frame_skip

    def _simulate(self) -> float:
        """Advance ``frame_skip`` physics steps; returns the servos' mechanical work sum |tau w| dt [J]."""
        return self.robot.advance(self.frame_skip)  # one compiled call (twin.py), latching as sleep_until

    def _observation(self) -> np.ndarray:
        """The observation now (the selected parts); also refreshes the contact margin."""
        full, _, self._margin = self._readout.read(self._last_action)
        return self._finish_observation(full)

    def _finish_observation(self, full: np.ndarray) -> np.ndarray:
        """The task's parts written into the full observation, then the selected parts."""
        task = self._layout.task
        if task is not None:
            self._task_observation(full[task])
        return full if self._obs_index is None else full[self._obs_index]

    def observation_slices(self) -> dict[str, slice]:
        """Where each ``observation_structure`` part sits in the observation vector."""
        out, start = {}, 0
        for name, size in self.observation_structure.items():
            out[name] = slice(start, start + size)
            start += size
        return out

    @property
    def is_healthy(self) -> bool:
        """Finite state, body height within ``healthy_z_range``, tilt at most ``max_tilt_rad``."""
        return healthy(self.data, self.ids.body, self.ids.root_qpos, self._healthy_z_range, self._max_tilt_rad)

    def _state_info(self) -> dict[str, Any]:
        x, y, z = self.data.qpos[self.ids.root_qpos : self.ids.root_qpos + 3].tolist()
        sx, sy, _ = self.ids.spawn
        roll, pitch, yaw = quat_rpy(*self.data.xquat[self.ids.body].tolist())
        return {
            "x_position": x,
            "y_position": y,
            "z_position": z,
            "distance_from_origin": math.hypot(x - sx, y - sy),
            "roll": roll,
            "pitch": pitch,
            "yaw": yaw,
        }

    def _margins(self) -> dict[str, float]:
        """The static stability margin: the twin's (feet in contact, CoM; see support.py) and the task's."""
        return {"stability_margin_m": self._margin, "contact_stability_margin_m": self._margin}

    # -- gymnasium API ------------------------------------------------------------------------
    def step(self, action):
        # np.clip(action as float64, -1, 1) in two ufuncs (NaN stays NaN); reshape: one action of action_dim
        a = np.minimum(np.maximum(action, -1.0, dtype=np.float64), 1.0).reshape(self.action_dim)
        qpos, r, servo = self.data.qpos, self.ids.root_qpos, self.robot.servo
        x0, y0 = qpos[r : r + 2].tolist()
        clamp_before = servo.clamp_events
        self.robot.command_joints(self._targets(a))  # the servo layer: validate, clamp, quantise
        work_j = self._simulate()
        full, is_healthy, self._margin = self._readout.read(a)  # the observation's last_action: a
        dt = self.dt
        x1, y1 = qpos[r : r + 2].tolist()
        vx, vy = (x1 - x0) / dt, (y1 - y0) / dt  # world frame [m/s]
        v_heading = heading_velocity((vx, vy), self.target_heading_rad)
        power_w = work_j / dt
        terms = reward_terms(self.weights, v_heading, a, self._last_action, power_w, is_healthy)
        reward = terms["reward_forward"] + terms["reward_ctrl"] + terms["reward_energy"] + terms["reward_survive"]
        self._last_action = a
        terminated = (not is_healthy) and self._terminate_when_unhealthy
        info = self._state_info()
        info.update(x_velocity=vx, y_velocity=vy, heading_velocity=v_heading, power_w=power_w, work_j=work_j,
                    clamped_joints=servo.clamp_events - clamp_before)
        info.update(terms)
        info.update(self._margins())
        info.update(self._task_info())
        if self.render_mode == "human":
            self.render()
        return self._finish_observation(full), reward, terminated, False, info  # truncation: TimeLimit wrapper

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options and "target_heading_rad" in options:
            self.target_heading_rad = float(options["target_heading_rad"])
        self.robot.reset(faults=self._episode_faults())
        self.faults = self.robot.faults
        self.robot.set_servo_power(True)
        d, ids, s = self.data, self.ids, self._reset_noise_scale
        d.qpos[ids.joint_qpos] += self.np_random.uniform(-s, s, size=(8, 3))
        d.qvel[:] = s * self.np_random.standard_normal(self.model.nv)
        mujoco.mj_forward(self.model, d)
        self._mass_weights = mass_weights(self.model, self._bodies)  # a missing leg's tibia weighs a horn
        self._last_action = np.asarray(self._task_reset(), dtype=np.float64)
        if self.render_mode == "human":
            self.render()
        obs = self._observation()
        info = {**self._state_info(), **self._margins(), **self._task_info(), "faults": tuple(str(f) for f in self.faults)}
        return obs, info

    def _episode_faults(self) -> tuple[Fault, ...]:
        """This episode's faults on top of the description's: the fixed list, or the sampler's draw."""
        arg = self._faults_arg
        if arg is None:
            return ()
        if not callable(arg):
            return arg
        drawn = arg(self.np_random)
        try:
            return parse_faults(drawn, self.desc.joint_limits_deg(), existing=self.desc.faults)
        except ConfigError as exc:
            raise ConfigError(f"the faults sampler returned a bad list: {exc}") from None

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: pass render_mode='rgb_array' (or depth_array, human) to make()")
            return None
        viewer = self.mujoco_renderer._get_viewer(self.render_mode)
        viewer.make_context_current()  # another env's close() may have released the current GL context
        if self._track_body:
            viewer.cam.lookat[:] = self.data.xpos[self.ids.body]
        return self.mujoco_renderer.render(self.render_mode)

    def close(self):
        if self.mujoco_renderer is not None:
            self.mujoco_renderer.close()
