"""The MuJoCo backend of the robot contract (spider.robot.hal.Robot): the digital twin the stack drives.

Commands take the real robot's path: joint targets -> ServoLayer.joints_to_ticks (validation,
clamping, 12-bit quantisation) -> ticks_to_joints -> the servos' position setpoints. Like a
PCA9685 at 50 Hz, a new pulse width takes effect at the start of the next PWM period: targets are
latched on 20 ms boundaries of sim time (10 physics steps of 2 ms). Servo power off disables the
actuator group (zero torque; gearbox damping and friction remain); power on holds the last target,
the servo slewing there from wherever the horn is at no-load speed.

With the lidar on, ``SweepingLidar.step_physics`` runs the steps: after each ``mj_step`` it casts
the rays due, from the poses (site_xpos, geom_xpos) ``mj_step`` leaves behind, which are those of
the time BEFORE the step (it computes them, then integrates), stamped with that time: the same as
casting between ``mj_step1`` and ``mj_step2``. It runs a PWM period per call at C speed
(spider_sim/lidar_kernel.py); the physics is bit-identical to plain ``mj_step``.

Sim-only extras (ground truth for evaluation code, never on the contract): ``true_pose``,
``true_pose_3d``, ``body_rpy``, ``body_height``, ``joint_positions``, ``joint_velocities``,
``actuator_torques``, ``foot_contacts``, ``foot_sites``, ``servo_targets``, ``model``, ``data``,
``collisions`` (contacts of the robot with walls and boxes), ``place_box`` (movable obstacles) and
``teleport`` (the kidnapped-robot test: carry the robot elsewhere), ``faults`` and ``inject_fault``
(damage switched on mid-run; the description's faults are built into the model, see spider_sim/faults.py).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable

import mujoco
import numpy as np

from spider.robot.description import RobotDescription, load_description, neutral_joints
from spider.errors import ConfigError
from spider.robot.faults import Fault, parse_faults
from spider.robot.hal import LidarModeInfo, LidarScan
from spider.robot.lidar_mode import RATE_RANGE_HZ, check_rate, check_sector, cut_sector, samples_per_rev
from spider.robot.servo import ServoLayer, pca9685_frequency
from spider_sim import faults as fault_model
from spider_sim.faults import FaultSites
from spider_sim.scene import PREFIX, build_scene
from spider_sim.spider_model import ACTUATOR_GROUP

mj_step = mujoco.mj_step
SIM_RATE_RANGE_HZ = RATE_RANGE_HZ[1]  # the twin's lidar is an RPLidar A1: its motor turns at 2-10 Hz


class SimRobot:
    """The spider in MuJoCo. ``world``: built-in name, map YAML path, a World, or None (flat floor).

    Args:
        world: the floor plan to build (see spider_sim.worlds.world); None gives an empty flat floor.
        seed: seeds everything random in the sim (lidar noise and drop-outs).
        description: the robot description (default: models/spider.yaml).
        lidar: sweep the lidar every physics step (False: no scans, fastest physics).
        wall_height_m: height of the walls built from the floor plan [m].
    """

    def __init__(self, world="office", seed: int = 0, description: RobotDescription | None = None,
                 lidar: bool = True, wall_height_m: float = 0.5):
        self.description = description if description is not None else load_description()
        if isinstance(world, (str, Path)):
            from spider_sim.worlds.world import load_world

            world = load_world(world)
        self.world = world
        self.model, self.ids = build_scene(self.description, world, wall_height_m)
        self._foot_of_geom = np.full(self.model.ngeom, 8)  # (ngeom,) geom id -> leg index, 8: not a foot
        has_foot = self.ids.foot_geom >= 0  # a missing leg (a fault in the description) has no foot geom
        self._foot_of_geom[self.ids.foot_geom[has_foot]] = np.flatnonzero(has_foot)
        tibias = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"{PREFIX}{leg}_tibia") for leg in self.description.leg_names]
        self._fault_sites = FaultSites(self.ids.actuator, np.array(tibias), self.ids.foot_geom)
        self._as_built = fault_model.snapshot(self.model)  # reset() undoes switched-on faults from this
        self._switched_on: tuple[Fault, ...] = ()
        robot_bodies = np.flatnonzero(self.model.body_rootid == self.model.body_rootid[self.ids.body])
        self._robot_geom = np.isin(self.model.geom_bodyid, robot_bodies)  # (ngeom,) geoms of the spider
        floor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._world_geom = ~self._robot_geom  # walls and movable boxes, not the floor
        if floor >= 0:
            self._world_geom[floor] = False
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        period_s = 1.0 / pca9685_frequency(self.description.boards[0].reference_clock_hz, self.description.servo.pwm_frequency_hz)
        self.latch_steps = max(1, round(period_s / self.dt))  # PWM period in physics steps (10)
        self._use_lidar = lidar
        self.reset(seed)

    # the contract ---------------------------------------------------------------------------
    def now(self) -> float:
        """Sim time [s]."""
        return float(self.data.time)

    def sleep_until(self, t: float) -> None:
        """Step physics (2 ms steps) until sim time reaches ``t``; targets latch on PWM periods."""
        if not math.isfinite(t):
            raise ValueError(f"sleep_until needs a finite time [s], got {t}")
        m, d, lidar, latch = self.model, self.data, self._lidar, self.latch_steps
        end = math.ceil(t / self.dt - 1e-6)
        while self._step < end:
            if self._pending is not None and self._step % latch == 0:
                d.ctrl[self.ids.ctrl] = self._pending
                self._pending = None
            n = min(end, (self._step // latch + 1) * latch) - self._step
            if lidar is None:
                mj_step(m, d, n)
            else:
                lidar.step_physics(d, n)  # mj_step n times, casting after each
            self._step += n
        mujoco.mj_kinematics(m, d)  # poses and sites agree with qpos for the sim-only readers

    def set_servo_power(self, on: bool) -> None:
        """Off: every servo limp (no torque). On: hold the last target (slewing from the horn's angle)."""
        if on and not self._powered:
            self.data.act[self.ids.act] = self.data.qpos[self.ids.joint_qpos]
        self.model.opt.disableactuator = 0 if on else (1 << ACTUATOR_GROUP)
        self._powered = bool(on)

    def command_joints(self, q: np.ndarray) -> None:
        """Joint targets (8, 3) [rad]: clamped and quantised by the servo layer; NaN raises, nothing changes."""
        ticks = self.servo.joints_to_ticks(q)
        self._pending = self.servo.ticks_to_joints(ticks)

    def scans(self) -> list[LidarScan]:
        """Complete lidar revolutions since the last call, oldest first (empty without a lidar),
        cut to the sector of the lidar mode."""
        if self._lidar is None:
            return []
        scans = self._lidar.pop_scans()
        return scans if self._sector is None else [cut_sector(s, self._sector) for s in scans]

    def set_lidar_mode(self, rate_hz: float | None, sector: tuple[float, float] | None) -> LidarModeInfo:
        """Motor rate [Hz] within 2-10 Hz (None: leave) and sector (None: 360 deg); see spider.robot.hal.LidarModeControl.

        The lidar samples at the description's fixed rate (rate_hz x samples_per_rev, 1980/s by
        default), so a faster motor gives fewer samples per revolution. A new rate restarts the
        sweep (the partial revolution is dropped); scans already queued are cut to the new sector.
        """
        if self._lidar is None:
            raise ConfigError("lidar mode: this SimRobot runs without a lidar (lidar=False)")
        rate = None if rate_hz is None else check_rate(rate_hz, SIM_RATE_RANGE_HZ)
        self._sector = check_sector(sector)  # both checked before anything changes
        if rate is not None and rate != self._lidar.rate_hz:
            spec = self.description.lidar
            self._lidar.set_rate(rate, samples_per_rev(spec.rate_hz * spec.samples_per_rev, rate))
        return self.lidar_mode()

    def lidar_mode(self) -> LidarModeInfo:
        """The lidar mode in force (rate, sector, samples per revolution before the cut)."""
        lo, hi = SIM_RATE_RANGE_HZ
        if self._lidar is None:
            return LidarModeInfo(0.0, None, 0, False, "no lidar in this sim (lidar=False)")
        return LidarModeInfo(self._lidar.rate_hz, self._sector, self._lidar.n, True,
                             f"sim {self.description.lidar.model}: motor {lo:g}-{hi:g} Hz; sector cut in software")

    def close(self) -> None:
        """Power the servos down."""
        self.set_servo_power(False)

    # sim-only -------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, faults: Iterable[Fault | dict] = ()) -> None:
        """Back to the spawn pose, neutral joints, servo power off, time 0; reseeds the lidar (and
        puts it back in the description's mode: its rate, 360 deg).

        The robot is the description's again (faults switched on by ``inject_fault`` are undone),
        with ``faults`` (entries as in the description) on top from the first step: stuck and
        offset joints start where their servo holds them.
        """
        if seed is not None:
            self.seed = int(seed)
        m, d, ids = self.model, self.data, self.ids
        extra = parse_faults(faults, self.description.joint_limits_deg(), existing=self.description.faults)  # all checked first
        fault_model.restore(m, d, self._as_built)
        for fault in extra:
            fault_model.switch_on(m, d, self._fault_sites, fault)
        self._switched_on = extra
        mujoco.mj_resetData(m, d)
        self.servo = ServoLayer(self.description)
        q0 = neutral_joints(self.description)
        target = self.servo.ticks_to_joints(self.servo.joints_to_ticks(q0))
        d.qpos[ids.joint_qpos] = q0
        d.ctrl[ids.ctrl] = target
        d.act[ids.act] = q0
        if self.faults:
            self._start_where_held(q0)
        self._pending: np.ndarray | None = None
        self._powered = True
        self.set_servo_power(False)
        self._step = 0
        mujoco.mj_forward(m, d)
        self._lidar = None
        self._sector: tuple[float, float] | None = None  # lidar mode: back to the description's on reset
        if self._use_lidar:
            from spider_sim.lidar import SweepingLidar

            rng = np.random.default_rng(self.seed)
            self._lidar = SweepingLidar(m, d, self.description.lidar, ids.lidar_site, rng)

    def _start_where_held(self, q0: np.ndarray) -> None:
        """Stuck joints start at their angle, offset joints at their offset (no jump on the first step)."""
        m, d, ids = self.model, self.data, self.ids
        for f in self.faults:
            if f.joint is None or f.kind not in ("stuck", "offset"):
                continue
            i, k = f.leg_index, f.joint_index
            lo, hi = self.description.joint_lower_rad[i, k], self.description.joint_upper_rad[i, k]
            q = np.deg2rad(f.value) if f.kind == "stuck" else q0[i, k] + np.deg2rad(f.value)
            d.qpos[ids.joint_qpos[i, k]] = np.clip(q, lo, hi)
            if f.kind == "stuck":
                d.act[ids.act[i, k]] = q

    @property
    def faults(self) -> tuple[Fault, ...]:
        """The faults acting now: the description's, then those switched on since the last reset."""
        return tuple(self.description.faults) + self._switched_on

    def inject_fault(self, fault: Fault | dict) -> Fault:
        """Sim only: switch a fault on mid-run (from the next physics step); ``reset`` switches it off.

        ``fault`` is a Fault or an entry as in the description (``{servo: L2.femur, kind: limp}``);
        a bad entry, or a second fault on a servo or leg that has one, raises ConfigError and
        changes nothing. A stuck servo slews to its angle at its speed; ``missing`` mid-run turns the tibia's and foot's geoms inert (no contacts,
        invisible) and the tibia's mass into the horn's (see spider_sim/faults.py).
        """
        (new,) = parse_faults([fault], self.description.joint_limits_deg(), existing=self.faults)
        fault_model.switch_on(self.model, self.data, self._fault_sites, new)
        self._switched_on += (new,)
        return new

    @property
    def servo_power(self) -> bool:
        return self._powered

    def true_pose(self) -> tuple[float, float, float]:
        """Ground-truth SE(2) body pose in the world: x [m], y [m], yaw [rad]."""
        pos, rot = self.data.xpos[self.ids.body], self.data.xmat[self.ids.body]
        return float(pos[0]), float(pos[1]), float(np.arctan2(rot[3], rot[0]))

    def true_pose_3d(self) -> tuple[np.ndarray, np.ndarray]:
        """Ground-truth body position (3,) [m] and orientation quaternion (4,) w, x, y, z."""
        return self.data.xpos[self.ids.body].copy(), self.data.xquat[self.ids.body].copy()

    def body_rpy(self) -> np.ndarray:
        """Body roll, pitch, yaw (3,) [rad] (ZYX Euler angles)."""
        w, x, y, z = self.data.xquat[self.ids.body]
        roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return np.array([roll, pitch, yaw])

    def body_height(self) -> float:
        """Height of the body origin (the coxa axes' plane) above the floor [m]."""
        return float(self.data.xpos[self.ids.body, 2])

    def joint_positions(self) -> np.ndarray:
        """Measured joint angles (8, 3) [rad]."""
        return self.data.qpos[self.ids.joint_qpos]

    def joint_velocities(self) -> np.ndarray:
        """Joint velocities (8, 3) [rad/s]."""
        return self.data.qvel[self.ids.joint_dof]

    def actuator_torques(self) -> np.ndarray:
        """Servo output torques (8, 3) [N m] of the last step (zero with power off)."""
        return self.data.actuator_force[self.ids.actuator]

    def servo_targets(self) -> np.ndarray:
        """The quantised joint targets the servos are holding now (8, 3) [rad]."""
        return self.data.ctrl[self.ids.ctrl]

    def foot_contacts(self) -> np.ndarray:
        """Which feet touch anything (8,) bool, from the last step's contacts."""
        touching = np.zeros(9, dtype=bool)
        touching[self._foot_of_geom[self.data.contact.geom[: self.data.ncon].ravel()]] = True
        return touching[:8]  # index 8 collects the non-foot geoms

    def teleport(self, x: float, y: float, yaw: float) -> None:
        """Sim only: carry the robot, legs and all, to body pose (x [m], y [m], yaw [rad]); height, tilt, joints kept."""
        m, d, adr = self.model, self.data, self.ids.root_qpos
        _, _, yaw0 = self.true_pose()
        dq = np.array([math.cos((yaw - yaw0) / 2), 0.0, 0.0, math.sin((yaw - yaw0) / 2)])
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, dq, d.qpos[adr + 3:adr + 7].copy())
        d.qpos[adr:adr + 2] = (x, y)
        d.qpos[adr + 3:adr + 7] = quat
        d.qvel[self.ids.root_dof:self.ids.root_dof + 6] = 0.0
        mujoco.mj_forward(m, d)

    def foot_sites(self) -> np.ndarray:
        """Foot centres in the world frame (8, 3) [m]."""
        return self.data.site_xpos[self.ids.foot_site].copy()

    def collisions(self) -> list[tuple[str, str]]:
        """Contacts now between the robot (body or legs) and world geometry other than the floor: (robot geom, world geom) names.

        Evaluation only (never on the contract): a navigation run should have none.
        """
        n = self.data.ncon
        if n == 0:
            return []
        g = self.data.contact.geom[:n]
        a, b = g[:, 0], g[:, 1]
        hit = (self._robot_geom[a] & self._world_geom[b]) | (self._robot_geom[b] & self._world_geom[a])
        out = []
        for i in np.flatnonzero(hit):
            r, w = (a[i], b[i]) if self._robot_geom[a[i]] else (b[i], a[i])
            out.append((mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, int(r)) or str(r),
                        mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, int(w)) or str(w)))
        return out

    def place_box(self, index: int, x: float, y: float, yaw: float = 0.0) -> None:
        """Put movable box ``index`` of the world down at (x, y) [m] (sim-only: the obstacle that appears)."""
        body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"movable_{index}")
        if body < 0:
            raise KeyError(f"the world has no movable box {index}")
        mid = int(self.model.body_mocapid[body])
        h = float(self.model.geom_size[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, f"movable_{index}"), 2])
        self.data.mocap_pos[mid] = [x, y, h]
        self.data.mocap_quat[mid] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        mujoco.mj_kinematics(self.model, self.data)
