"""spider/Walk-v0: learn to walk from scratch by commanding the 24 servo targets (Ant-v5 conventions)."""

from __future__ import annotations

import numpy as np
from gymnasium import utils

from spider_sim.envs.base import SpiderEnv


class WalkEnv(SpiderEnv, utils.EzPickle):
    r"""
    ## Description
    The spider twin: a 3.47 kg robot with eight legs of three DS3218 servos each (coxa yaw, femur and
    tibia pitch), built from ``models/spider.yaml``. The goal is to walk along a target heading
    (default: the world x axis) by choosing the 24 servo position targets. The targets take the
    real robot's path (``SimRobot.command_joints``): ``spider.robot.servo.ServoLayer`` clamps them to the
    joint limits and quantises them to PCA9685 ticks (0.44 deg of joint angle), the pulse latches at the
    start of the next 50 Hz PWM period (every 20 ms of sim time), and the MuJoCo ``pid`` servos
    are limited to the datasheet's no-load speed (6.5 rad/s) and stall torque (1.86 N m). A policy
    learned here therefore means the same on the robot: send its targets at 50 Hz.

    Note: with the default ``frame_skip=5`` one step is 10 ms, half a PWM period, so the servos
    take every second action (the one given at the start of each 20 ms period). ``frame_skip=10``
    matches the servo rate one to one. ``observation["joint_targets"]`` shows what the servos hold.

    ## Action Space
    `Box(-1, 1, (24,), float32)`: one normalised joint target per servo, in leg order L1 L2 L3 L4
    (left, front to back) R1 R2 R3 R4 (right), joints coxa, femur, tibia within each leg
    (index = 3 * leg + joint). The target is ``q = mid + a * (upper - lower) / 2`` over the joint's
    range from the description (joint convention of ``gait/kinematics.py``):

    | Num       | Action                                 | Min | Max | Joint        | Range [deg]  | Unit       |
    |-----------|----------------------------------------|-----|-----|--------------|--------------|------------|
    | 3k + 0    | coxa (yaw) target of leg k             | -1  | 1   | `{leg}_coxa` | [-50, 50]    | angle (rad)|
    | 3k + 1    | femur (pitch, + lifts) target of leg k | -1  | 1   | `{leg}_femur`| [-70, 85]    | angle (rad)|
    | 3k + 2    | tibia (pitch, + lifts) target of leg k | -1  | 1   | `{leg}_tibia`| [-165, -15]  | angle (rad)|

    The neutral standing pose is a = (0, 0.165, -0.121) for every leg (``env.unwrapped.neutral_action``).

    ## Observation Space
    `Box(-inf, inf, (115,), float64)`; ``env.unwrapped.observation_structure`` names the parts in
    order (sizes) and ``observation_slices()`` gives their slices:

    | Num     | Observation                                         | Part (observation_structure) | Unit      |
    |---------|-----------------------------------------------------|------------------------------|-----------|
    | 0       | body height (freejoint z)                           | `body_height`                | m         |
    | 1-4     | body orientation quaternion w, x, y, z (world)      | `body_orientation`           | -         |
    | 5-7     | body linear velocity, body frame (x fwd, y left)    | `body_linear_velocity`       | m/s       |
    | 8-10    | body angular velocity, body frame                   | `body_angular_velocity`      | rad/s     |
    | 11-34   | quantised joint targets the servos hold now         | `joint_targets`              | rad       |
    | 35-58   | joint positions                                     | `joint_positions`            | rad       |
    | 59-82   | joint velocities                                    | `joint_velocities`           | rad/s     |
    | 83-90   | foot contacts L1..R4 (1 = touching)                 | `foot_contacts`              | -         |
    | 91-114  | the last action (clipped to [-1, 1])                | `last_action`                | -         |

    The x, y position is not observed (position-agnostic policies, as Ant-v5); it is in ``info``.
    Everything but `joint_targets` and `last_action` is sim truth the real robot does not measure
    (its servos report no position, it has no IMU): ``observation_parts="robot"`` keeps only those.

    ## Rewards
    ``reward = reward_forward + reward_ctrl + reward_energy + reward_survive`` with

    - *reward_forward* = `forward_reward_weight` * v_h, with v_h = (xy_after - xy_before) / dt . (cos h, sin h)
      the body's velocity along the target heading h = `target_heading_rad` (world frame), dt = 2 ms * frame_skip.
    - *reward_ctrl* = -`ctrl_cost_weight` * ||a_t - a_{t-1}||^2: the action's change (jerk on the servos;
      for position servos the size of the action itself means nothing). a_{-1} is the neutral pose.
    - *reward_energy* = -`energy_cost_weight` * P, P = mean over the step of sum_j |tau_j * qdot_j|:
      the servos' mechanical power [W].
    - *reward_survive* = `healthy_reward` while healthy, else 0.

    All four are in ``info`` (costs negative, as Ant-v5) and add up to the reward exactly.

    ## Starting State
    The spawn pose of the world (flat floor: the origin, heading +x) standing at the neutral pose
    with servo power on; joint angles + U(-s, s) and all velocities + N(0, s^2), s = `reset_noise_scale`.

    ## Episode End
    ### Termination
    If `terminate_when_unhealthy` (default), when unhealthy: the state is not finite (or MuJoCo
    flagged a NaN/inf/huge state and reset its data, which would otherwise look healthy), the body height
    is outside `healthy_z_range` (too low: lying on the floor), or the body's tilt (angle between its
    z axis and the world's) exceeds `max_tilt_rad` (flipped or falling over).
    ### Truncation
    TimeLimit: 1000 steps (10 s at frame_skip 5) by default (`max_episode_steps` of ``gymnasium.make``).

    ## Info
    ``x_position, y_position, z_position`` [m], ``distance_from_origin`` (from the spawn) [m], ``roll,
    pitch, yaw`` [rad], ``x_velocity, y_velocity, heading_velocity`` [m/s], ``power_w`` [W], ``work_j``
    [J], ``clamped_joints`` (targets the servo layer clamped this step), the four ``reward_*`` terms and
    ``stability_margin_m`` [m], the static stability margin the twin has now: the robot's centre of mass
    over the support polygon of the feet in contact (``gait.stability``'s definition: positive inside,
    minus the distance outside, <= 0 with fewer than three feet down, -inf with none; see
    spider_sim/envs/support.py), also as ``contact_stability_margin_m`` (the key both envs share);
    ``reset`` returns the state keys, the margins and ``faults``.

    ## Arguments
    ``gymnasium.make("spider/Walk-v0", frame_skip=10, world="office", ...)``

    | Parameter                  | Type        | Default       | Description                                           |
    |----------------------------|-------------|---------------|-------------------------------------------------------|
    | `description`              | str / Path  | `None`        | robot description YAML (default models/spider.yaml)   |
    | `world`                    | str / Path  | `None`        | built-in world name or map YAML; None: flat floor     |
    | `frame_skip`               | int         | `5`           | 2 ms physics steps per env step                       |
    | `target_heading_rad`       | float       | `0.0`         | direction to walk, world frame (also `reset(options=)`) |
    | `forward_reward_weight`    | float       | `10.0`        | weight of reward_forward [per m/s]                    |
    | `ctrl_cost_weight`         | float       | `0.02`        | weight of reward_ctrl                                 |
    | `energy_cost_weight`       | float       | `0.05`        | weight of reward_energy [per W]                       |
    | `healthy_reward`           | float       | `0.5`         | reward_survive per healthy step                       |
    | `terminate_when_unhealthy` | bool        | `True`        | end the episode when unhealthy                        |
    | `healthy_z_range`          | (float, float) | `(0.05, 0.30)` | healthy body heights [m] (standing: 0.11)        |
    | `max_tilt_rad`             | float       | `1.0`         | largest healthy body tilt [rad]                       |
    | `reset_noise_scale`        | float       | `0.01`        | s of the starting state noise                         |
    | `faults`                   | list / callable | `None`  | damage per episode on top of the description's: entries as in its `faults:` section (`[{"servo": "L2.femur", "kind": "limp"}]`), or a sampler `rng -> list` called at each reset; `info["faults"]` names them |
    | `observation_parts`        | str / list  | `None`        | keep only these parts (canonical order); `"robot"`: only what the real robot knows too (its commands: `joint_targets`, `last_action`) |
    | `render_mode`              | str         | `None`        | `human`, `rgb_array` or `depth_array`                 |
    | `width`, `height`          | int         | `480`         | image size [px]                                       |
    | `camera_id`, `camera_name` | int / str   | `None`        | a model camera; default: free camera following the body |
    | `default_camera_config`    | dict        | see base.py   | MjvCamera attributes (distance, elevation, azimuth)   |

    Headless rendering: set ``MUJOCO_GL=egl`` before importing gymnasium or mujoco.

    ## Version History
    * v0: initial version (MuJoCo 4, servo layer and 50 Hz PWM latching of the robot backend).
    """

    def __init__(self, **kwargs):
        utils.EzPickle.__init__(self, **kwargs)
        super().__init__(**kwargs)
        lo, hi = self.desc.joint_lower_rad, self.desc.joint_upper_rad
        self._mid, self._half = (lo + hi) / 2, (hi - lo) / 2  # (8, 3) [rad]
        self.neutral_action = self.joints_to_action(self.q_neutral)  # (24,)

    def action_to_joints(self, action: np.ndarray) -> np.ndarray:
        """Normalised action (24,) in [-1, 1] -> joint targets (8, 3) [rad]."""
        return self._mid + np.asarray(action, dtype=np.float64).reshape(8, 3) * self._half

    def joints_to_action(self, q: np.ndarray) -> np.ndarray:
        """Joint targets (8, 3) [rad] -> the normalised action (24,)."""
        return ((np.asarray(q, dtype=np.float64) - self._mid) / self._half).ravel()

    def _targets(self, action: np.ndarray) -> np.ndarray:
        return self.action_to_joints(action)

    def _task_reset(self) -> np.ndarray:
        return self.neutral_action.copy()
