"""The walking task: move along a heading at a target speed without falling (dm_control composer Task).

Reward per control step, in [0, 1] as in dm_control's suite: ``tolerance(v_heading, (v*, inf),
margin=v*, linear)``, v_heading the body's displacement over the step along ``heading_rad``
divided by the step [m/s]: 0 standing still, 1 at or above the target speed. The episode ends
(discount 0) when the twin is unhealthy, with the gym envs' test (spider_sim/envs/reward.py:
non-finite state, body height outside ``healthy_z_range``, tilt above ``max_tilt_rad``).
"""

from __future__ import annotations

import numpy as np
from dm_control import composer, mjcf
from dm_control.utils import rewards

from spider.errors import ConfigError
from spider_sim.dm.arena import SpiderArena
from spider_sim.dm.walker import SpiderWalker
from spider_sim.envs.reward import healthy
from spider_sim.spider_model import TIMESTEP_S, yaw_quat

CONTROL_TIMESTEP_S = 0.02  # one 50 Hz PWM period: a new target per period, as on the robot


class Walk(composer.Task):
    """Walk along ``heading_rad`` (world frame) at ``target_speed_mps``."""

    def __init__(self, walker: SpiderWalker, arena: SpiderArena, target_speed_mps: float = 0.1, heading_rad: float = 0.0,
                 healthy_z_range: tuple[float, float] = (0.05, 0.30), max_tilt_rad: float = 1.0,
                 control_timestep_s: float = CONTROL_TIMESTEP_S):
        if target_speed_mps <= 0:
            raise ConfigError(f"walk task: target_speed_mps must be > 0 [m/s], got {target_speed_mps}")
        self._walker, self._arena = walker, arena
        walker.create_root_joints(arena.attach(walker))
        for obs in walker.observables.proprioception + walker.observables.kinematic_sensors:
            obs.enabled = True
        walker.observables.body_height.enabled = True
        walker.observables.stability_margin.enabled = True
        self.target_speed_mps, self.heading_rad = float(target_speed_mps), float(heading_rad)
        self._z_range, self._max_tilt_rad = (float(healthy_z_range[0]), float(healthy_z_range[1])), float(max_tilt_rad)
        self.set_timesteps(control_timestep=control_timestep_s, physics_timestep=TIMESTEP_S)
        self._xy_before = np.zeros(2)
        self._v_heading = 0.0
        self._failed = False

    @property
    def root_entity(self):
        return self._arena

    @property
    def walker(self) -> SpiderWalker:
        return self._walker

    def initialize_episode(self, physics, random_state):
        self._walker.initialize_episode(physics, random_state)
        x, y, yaw = self._arena.spawn
        self._walker.set_pose(physics, position=[x, y, self._walker.spawn_height_m], quaternion=yaw_quat(yaw))
        self._walker.set_velocity(physics, velocity=np.zeros(3), angular_velocity=np.zeros(3))
        self._xy_before = self._xy(physics)
        self._v_heading, self._failed = 0.0, False

    def _xy(self, physics) -> np.ndarray:
        return np.array(physics.bind(self._walker.root_body).xpos[:2])

    def before_step(self, physics, action, random_state):
        self._xy_before = self._xy(physics)
        self._walker.apply_action(physics, action, random_state)

    def after_step(self, physics, random_state):
        v = (self._xy(physics) - self._xy_before) / self.control_timestep
        self._v_heading = float(v[0] * np.cos(self.heading_rad) + v[1] * np.sin(self.heading_rad))
        body = int(physics.bind(self._walker.root_body).element_id)
        root_qpos = int(physics.bind(mjcf.get_frame_freejoint(self._walker.mjcf_model)).qposadr)
        self._failed = not healthy(physics.data.ptr, body, root_qpos, self._z_range, self._max_tilt_rad)

    @property
    def heading_velocity_mps(self) -> float:
        """Body speed along the heading over the last control step [m/s]."""
        return self._v_heading

    def get_reward(self, physics) -> float:
        v = self.target_speed_mps
        return float(rewards.tolerance(self._v_heading, (v, float("inf")), margin=v, sigmoid="linear", value_at_margin=0.0))

    def should_terminate_episode(self, physics) -> bool:
        return self._failed

    def get_discount(self, physics) -> float:
        return 0.0 if self._failed else 1.0
