"""The spider as a dm_control walker: spider_sim/spider_model.py's MJCF, actions through the servo layer.

The MJCF is the one the gym envs and SimRobot use (built from the robot description with MjSpec,
written out and read back by ``dm_control.mjcf``), minus its free joint: as in dm_control's
locomotion walkers, the task adds the free joint to the attachment frame. An action is the 24
joint targets [rad] (L1 coxa, femur, tibia ... R4), bounded by the joint limits (the actuators'
ctrlrange). ``apply_action`` sends them through ``spider.robot.servo.ServoLayer`` as the robot does:
validated (NaN or a wrong shape raises, nothing changes), clamped to the limits (counted in
``clamp_events``), quantised to PCA9685 ticks; the ``pid`` servos then limit speed and torque.
With the suite's 20 ms control step (one 50 Hz PWM period) a target takes effect at the start of
the period, as on the robot and in SimRobot.

``faults``: a list as in the description's ``faults:`` section is built into the MJCF with the
description's own (a missing leg has no tibia or foot geom); a sampler ``rng -> list`` is drawn
each episode (rng seeded from the episode's random state) and switched on in the compiled model
(spider_sim/faults.py), the model itself staying the same.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable
from dm_control.locomotion.walkers import base

from spider.errors import ConfigError
from spider.robot.description import RobotDescription, load_description, neutral_joints
from spider.robot.faults import Fault, parse_faults
from spider.robot.servo import ServoLayer
from spider_sim import faults as fault_model
from spider_sim.envs.support import contact_margin
from spider_sim.faults import STUCK_HALF_RANGE_RAD, FaultSites
from spider_sim.spider_model import build_spider_spec, joint_names


class SpiderWalker(base.Walker):
    """The 8-legged, 24-servo spider (joint-target actions in radians)."""

    def _build(self, description: RobotDescription | None = None, name: str = "spider", joint_noise_rad: float = 0.01,
               faults: Any = None):
        self.desc = description if isinstance(description, RobotDescription) else load_description(description)
        self._fault_sampler = faults if callable(faults) else None
        if faults is not None and not callable(faults):  # a fixed list is built into the MJCF, as the description's
            self.desc = self.desc.with_faults((*self.desc.faults, *faults))
        self.faults: tuple[Fault, ...] = self.desc.faults
        root = mjcf.from_xml_string(build_spider_spec(self.desc).to_xml())
        root.model = name
        root.find("joint", "root").remove()  # the task's attachment frame gets the free joint
        imu = root.find("site", "imu")
        root.sensor.add("gyro", name="gyro", site=imu)
        root.sensor.add("accelerometer", name="accelerometer", site=imu)
        root.sensor.add("framequat", name="framequat", objtype="site", objname=imu)
        self._mjcf_root = root
        names = joint_names(self.desc)
        self._joints = [root.find("joint", n) for n in names]
        self._actuators = [root.find("actuator", n) for n in names]
        lo, hi = self.desc.joint_lower_rad.ravel(), self.desc.joint_upper_rad.ravel()
        for joint, actuator, a, b in zip(self._joints, self._actuators, lo, hi):  # full precision (to_xml writes 6 digits)
            joint.range = actuator.ctrlrange = [float(a), float(b)]
        for f in self.desc.faults:  # a stuck servo's setpoint range is its angle
            if f.kind == "stuck":
                at = float(np.deg2rad(f.value))
                self._actuators[3 * f.leg_index + f.joint_index].ctrlrange = [at - STUCK_HALF_RANGE_RAD, at + STUCK_HALF_RANGE_RAD]
        self._feet = [root.find("geom", f"foot_{leg}") for leg in self.desc.leg_names]  # None: a missing leg's
        self._tibias = [root.find("body", f"{leg}_tibia") for leg in self.desc.leg_names]
        self._as_built: dict[str, np.ndarray] | None = None
        self._body = root.find("body", "body")
        self.spawn_height_m = float(self._body.pos[2])  # the body's centre at the stance height [m]
        self._body.pos = [0.0, 0.0, 0.0]  # the free joint's position is the body's, as in SimRobot
        self.q_neutral = neutral_joints(self.desc)  # (8, 3) [rad]
        self.joint_noise_rad = float(joint_noise_rad)
        self.servo = ServoLayer(self.desc)

    def _build_observables(self) -> "SpiderObservables":
        return SpiderObservables(self)

    @property
    def mjcf_model(self):
        return self._mjcf_root

    @property
    def actuators(self):
        return tuple(self._actuators)

    @property
    def root_body(self):
        return self._body

    @property
    def observable_joints(self):
        return tuple(self._joints)

    @property
    def ground_contact_geoms(self):
        return tuple(f for f in self._feet if f is not None)

    @property
    def clamp_events(self) -> int:
        """Joint targets clamped to their limits since the episode began."""
        return self.servo.clamp_events

    def apply_action(self, physics, action, random_state):
        """Joint targets (24,) [rad] -> servo layer (validate, clamp, quantise) -> the servos' setpoints."""
        del random_state
        ticks = self.servo.joints_to_ticks(np.asarray(action, dtype=float).reshape(8, 3))
        physics.bind(self._actuators).ctrl = self.servo.ticks_to_joints(ticks).ravel()

    def _switch_faults(self, physics, random_state) -> None:
        """The sampler's faults for this episode, switched on in the compiled model after undoing the last episode's."""
        model, data = physics.model.ptr, physics.data.ptr
        if self._as_built is None:
            self._as_built = fault_model.snapshot(model)
        fault_model.restore(model, data, self._as_built)
        rng = np.random.default_rng(random_state.randint(2**32))
        try:
            drawn = parse_faults(self._fault_sampler(rng), self.desc.joint_limits_deg(), existing=self.desc.faults)
        except ConfigError as exc:
            raise ConfigError(f"the faults sampler returned a bad list: {exc}") from None
        feet = np.array([-1 if f is None else int(physics.bind(f).element_id) for f in self._feet])
        sites = FaultSites(np.asarray(physics.bind(self._actuators).element_id).reshape(8, 3),
                           np.asarray(physics.bind(self._tibias).element_id), feet)
        for fault in drawn:
            fault_model.switch_on(model, data, sites, fault)
        self.faults = self.desc.faults + drawn

    def initialize_episode(self, physics, random_state):
        """Neutral stance (plus uniform joint noise of ``joint_noise_rad``), servos holding it, a fresh servo layer;
        with a faults sampler, this episode's faults switched on first."""
        if self._fault_sampler is not None:
            self._switch_faults(physics, random_state)
        self.servo = ServoLayer(self.desc)
        s = self.joint_noise_rad
        q = self.q_neutral.ravel() + random_state.uniform(-s, s, size=24)
        physics.bind(self._joints).qpos = q
        physics.bind(self._joints).qvel = 0.0
        target = self.servo.ticks_to_joints(self.servo.joints_to_ticks(self.q_neutral)).ravel()
        physics.bind(self._actuators).ctrl = target
        physics.bind(self._actuators).act = q  # the pid servos' slewed setpoint starts at the horn angle

    def stability_margin(self, physics) -> np.ndarray:
        """(1,) the gym envs' contact margin: the robot's CoM (subtree_com of the root body, current after a
        dm_control step) over the centres of the feet in contact, world frame [m]."""
        contacts = self.foot_contacts(physics).astype(bool)
        feet = np.zeros((8, 3))
        present = [i for i, f in enumerate(self._feet) if f is not None]
        feet[present] = physics.bind([self._feet[i] for i in present]).xpos
        com = physics.bind(self._body).subtree_com[:2]
        return np.array([contact_margin(com, feet, contacts)])

    def foot_contacts(self, physics) -> np.ndarray:
        """(8,) 1.0 where a foot touches anything."""
        ids = np.array([-1 if f is None else physics.bind(f).element_id for f in self._feet])  # -1 never touches
        c = physics.data.contact
        touching = np.isin(ids, c.geom1) | np.isin(ids, c.geom2)
        return touching.astype(np.float64)


class SpiderObservables(base.WalkerObservables):
    """Proprioception (joint angles, velocities, servo targets, foot contacts) and the IMU site's sensors."""

    @composer.observable
    def joints_vel(self):
        return observable.MJCFFeature("qvel", self._entity.observable_joints)

    @composer.observable
    def servo_targets(self):
        return observable.MJCFFeature("ctrl", self._entity.actuators)

    @composer.observable
    def foot_contacts(self):
        return observable.Generic(self._entity.foot_contacts)

    @composer.observable
    def stability_margin(self):
        """(1,) static stability margin [m]: the CoM over the feet touching now (spider_sim/envs/support.py; -inf: no foot down)."""
        return observable.Generic(self._entity.stability_margin)

    @composer.observable
    def body_height(self):
        return observable.Generic(lambda physics: np.array([physics.bind(self._entity.root_body).xpos[2]]))

    @property
    def proprioception(self):
        return [self.joints_pos, self.joints_vel, self.servo_targets, self.foot_contacts] + \
            self._collect_from_attachments("proprioception")
