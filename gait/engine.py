"""The gait engine: commands in, joint targets out, one 50 Hz tick at a time.

Per tick: apply the command, slew posture and body twist within their limits, advance the cycle
phase, move stance feet with the ground and swing feet along their lift/land curves (walking
frame), place the body over the feet (posture), and solve leg IK. Modes: stand, walk, stopping
(finish the cycle, feet down at neutral, as the original SingleLegGait's pre-stop/stopping states),
single (one leg driven, seven stand), recover (that leg swings back to neutral), limp (power off).

Lost legs (``GaitParams.lost_legs``, LegLost / LegRestored): a lost leg is folded clear and never
put down, the working legs walk a re-phased pattern (gait/lost_legs.py) and the body shifts in x, y
along a schedule that keeps the CoM inside the support polygon (gait/body.py). A change of the lost
set is taken while standing: a walking robot stops, folds (or puts down) the leg, then walks on.
Every tick the static stability margin of the body origin over the stance feet is computed
(gait/stability.py) and exposed as ``stability_margin_m``. A dragging leg (``dragging_legs``, a lost
leg whose femur cannot lift it) is trailed with its coxa along the walk instead of folded.

The heading trim (``heading_trim`` t) overlays any pattern: the left legs' stance stroke is scaled
by 1 - t and the right legs' by 1 + t (on top of a custom pattern's own stride scales), which turns
the body open loop against a damaged robot's drift; the commanded twist and the odometry are unchanged.

The "custom" pattern (``pattern: custom`` with a ``custom:`` block, gait.params.CustomGait) gives
every leg its own phase offset, duty, stride scale and neutral placement, and holds a body shift:
what a gait repertoire (MAP-Elites) searches over. Its placement is fixed for the engine's life;
lost legs override its rhythm with the re-phased pattern, as for any other.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from gait import commands as cmd
from gait.body import ShiftSchedule, feet_in_body, feet_in_walk, posture_pose, shift_at, shift_schedule
from gait.foot_trajectory import (
    foot_velocity, hermite5_point, return_swing, slew_point, stance_step, swing_height, touchdown_targets,
)
from gait.kinematics import LegGeometry, foot_positions, leg_ik, neutral_feet, planar_reach
from gait.limits import limit_twist, slew_twist
from gait.lost_legs import (MIN_LEGS, FaultPattern, drag_q, fault_pattern, folded_q, one_side, one_side_neutral, one_side_params,
                            one_side_pattern, working_legs)
from gait.odometry import GaitOdometry
from gait.params import GaitParams
from gait.phase import CUSTOM, custom_pattern, leg_phases, pattern
from gait.stability import stability_margin
from gait.transitions import entry_phase

_MIN_SWING = 0.4  # a swing never starts with less than this fraction of its nominal time left
_SCHEDULE_TWIST_STEP = np.array([0.01, 0.01, 0.02])  # the body shift is planned for the twist rounded to this (m/s, m/s, rad/s)
_ZERO_TWIST = np.zeros(3)
_ZERO_TWIST.flags.writeable = False


class GaitEngine:
    """Omnidirectional eight-leg gait over a LegGeometry; ``step(command, dt) -> q (8, 3) [rad]``.

    A new engine assumes the robot stands at neutral (the sim spawns so), with the legs of
    ``params.lost_legs`` already folded. ``start_limp=True``
    assumes it lies unpowered (the real robot at boot): the first ServoPower(True) then stands it
    up from lying (sit pose, then the body height slews up) instead of snapping to neutral.
    """

    def __init__(self, geom: LegGeometry, params: GaitParams, start_limp: bool = False) -> None:
        self.geom, self.params = geom, params
        self.neutral = neutral_feet(geom, params.stance_foot_radius_m, params.body_height_m, params.foot_ball_m)  # (8, 3)
        self._custom = params.custom if params.pattern == CUSTOM else None
        self._leg_duty: np.ndarray | None = None  # (8,) per-leg duty of the custom pattern while it walks, else None
        self._stride_scale: np.ndarray | None = None  # (8,) per-leg stance stroke scale of the custom pattern
        if self._custom is not None:
            self.neutral = _placed(geom, self.neutral, self._custom)
        self._base_neutral, self._base_params = self.neutral, params  # what one_side_* change while 3 legs of a side are lost
        self.neutral, self.params = self._one_side(params.lost_legs)
        self.feet = self.neutral.copy()  # (8, 3) foot centres in the walking frame [m]
        self.reach = planar_reach(geom, float(self.neutral[0, 2] - geom.mount[0, 2]))  # where a stance foot can be
        self.mode = "stand"
        self.lost = ~working_legs(params.lost_legs)  # (8,) bool: folded, never put down
        self.fault: FaultPattern | None = None  # the re-phased pattern while legs are lost
        self._fault_limits: tuple[GaitParams, GaitParams] | None = None  # (params, params with the re-phased swing limit)
        self._lost_request: frozenset[int] | None = None  # a new lost set, taken at the next standing moment
        self._fold_q = np.tile(folded_q(geom), (8, 1))  # (8, 3) commanded joints of the lost legs [rad]
        self.dragging = np.isin(np.arange(8), params.dragging_legs)  # (8,) bool: lost legs that cannot be lifted
        self.shift = np.zeros(2)  # body shift (x, y) in the walking frame [m] (0 while no leg is lost)
        self._shift_goal = np.zeros(2)
        self._entry_phi: float | None = None  # walking start with lost legs: the entry phase being shifted to
        self._schedule_key: tuple | None = None
        self._schedule: ShiftSchedule | None = None
        self.stability_margin_m = float("nan")  # static stability margin of this tick [m] (NaN while limp)
        self._set_pattern(params.pattern)
        self.phi = 0.0
        self.phases = np.zeros(8)  # (8,) per-leg cycle phase in [0, 1)
        self.in_stance = np.ones(8, dtype=bool)  # (8,)
        self.twist = np.zeros(3)  # executed body twist (vx, vy, wz) after limits
        self.target_twist = np.zeros(3)
        self._lift_xy = np.zeros((8, 2))
        self._lift_v = np.zeros((8, 2))
        self._lift_z = self.neutral[:, 2].copy()
        self._lift_phase = np.zeros(8)
        self._pending_pattern: str | None = None
        self._targets_key: tuple | None = None  # what _targets() was last computed for
        self._targets_value: tuple[np.ndarray, np.ndarray] = (np.zeros(3), np.zeros((8, 2)))
        self.height_m = params.body_height_m
        self.lean = np.zeros(2)  # (roll, pitch) [rad]
        self._posture_target = np.array([params.body_height_m, 0.0, 0.0])
        self._single: tuple[int, str, np.ndarray] | None = None  # active (leg, "joints"|"foot", target)
        self._single_request: tuple[int, str, np.ndarray] | None = None
        self._single_q = np.zeros(3)
        self._recover_t = 0.0
        self._recover_legs = np.zeros(8, dtype=bool)
        self.ik_clamped_ticks = 0  # leg-ticks whose foot target was out of reach
        self.odom = GaitOdometry(
            params.odom_sigma_xy_per_sqrt_m, params.odom_sigma_yaw_per_sqrt_m, params.odom_sigma_yaw_per_sqrt_rad
        )
        self.foot_targets = np.zeros((8, 3))  # (8, 3) foot centres in the body frame [m]
        self.q = np.zeros((8, 3))
        if start_limp:
            self.mode = "limp"
        self.in_stance &= ~self.lost
        self._solve()
        self._update_margin()

    # ---- public API -------------------------------------------------------------------------
    def step(self, command: cmd.GaitCommand | None, dt: float) -> np.ndarray:
        """Advance one tick of ``dt`` [s] under ``command`` (None: keep the last) -> q (8, 3) [rad]."""
        if command is not None:
            self._apply(command)
        self._slew_posture(dt)
        self._slew_twist(dt)
        if self.mode in ("walk", "stopping"):
            self._walk(dt)
        elif self.mode == "single":
            self._drive_single(dt)
        elif self.mode == "recover":
            self._recover(dt)
        if self.mode == "stand":
            self._from_stand()
        if self.lost.any() or self.shift.any() or self._custom is not None:
            self._fold(dt)
            self._slew_shift(dt)
        self.in_stance &= ~self.lost
        self.odom.integrate(self.twist, dt)
        self._solve()
        self._update_margin()
        return self.q.copy()

    def odometry(self) -> tuple[np.ndarray, np.ndarray]:
        """Integrated commanded body motion: pose (3,) (x, y, yaw) in the start frame, covariance (3, 3)."""
        return self.odom.pose.copy(), self.odom.cov.copy()

    @property
    def body_pose(self) -> np.ndarray:
        """Body pose (6,) relative to the walking frame (x, y, z, roll, pitch, yaw)."""
        return posture_pose(self.height_m, self.params.body_height_m, self.lean[0], self.lean[1], self.shift[0], self.shift[1])

    @property
    def lost_legs(self) -> tuple[int, ...]:
        """The legs (0..7) folded now (a pending LegLost / LegRestored is taken at the next standing moment)."""
        return tuple(np.flatnonzero(self.lost).tolist())

    @property
    def pattern_name(self) -> str:
        return self.pattern.name

    @property
    def standing_still(self) -> bool:
        """True once stopped at neutral with posture reached (nothing moving)."""
        return self.mode == "stand" and not np.any(np.abs(self._posture_target - [self.height_m, *self.lean]) > 1e-6)

    # ---- commands -----------------------------------------------------------------------------
    def _apply(self, c: cmd.GaitCommand) -> None:
        if isinstance(c, cmd.Walk):
            self.target_twist = np.array([c.vx, c.vy, c.wz], dtype=float)
            if not np.all(np.isfinite(self.target_twist)):
                raise ValueError(f"Walk needs finite vx, vy, wz, got {c}")
            self._single_request = None
            self._release_leg()
        elif isinstance(c, cmd.Stop):
            self.target_twist = np.zeros(3)
            self._single_request = None
            self._release_leg()
        elif isinstance(c, cmd.ServoPower):
            self._power(bool(c.on))
        elif isinstance(c, (cmd.LegJoints, cmd.LegFoot)):
            self._request_leg(c)
        elif isinstance(c, cmd.SetPattern):
            if not (c.name == CUSTOM and self._custom is not None):
                pattern(c.name)  # validates
            if self.lost.any() or self._lost_request is not None:
                self._base_pattern, self._pending_pattern = c.name, None  # the re-phased pattern rules until every leg works
                if not self.lost.any() and self.mode not in ("walk", "stopping"):
                    self._set_pattern(c.name)
            elif c.name == self.pattern.name:
                self._pending_pattern = None  # repeated every tick by a source, or a switch taken back
            elif self.mode in ("walk", "stopping"):
                self._pending_pattern = c.name  # taken at the next moment with every foot down
            else:
                self._set_pattern(c.name)
        elif isinstance(c, cmd.Posture):
            target = np.array([c.height_m, c.roll, c.pitch], dtype=float)
            if not np.all(np.isfinite(target)) or target[0] <= 0:
                raise ValueError(f"Posture needs a positive height and finite lean, got {c}")
            self._posture_target = target
        elif isinstance(c, (cmd.LegLost, cmd.LegRestored)):
            self._request_lost(c)
        else:
            raise ValueError(
                f"unknown command {c!r}; expected one of Walk, Stop, ServoPower, LegJoints, LegFoot, SetPattern, Posture, "
                "LegLost, LegRestored"
            )

    def _request_lost(self, c: cmd.LegLost | cmd.LegRestored) -> None:
        """Validate the new lost set now (ValueError, nothing changed); take it at the next standing moment.

        The pattern search (a fraction of a second, once per lost set) runs then too, never mid-stride.
        """
        leg = cmd.leg_index(c.leg)
        current = self._lost_request if self._lost_request is not None else frozenset(self.lost_legs)
        new = current | {leg} if isinstance(c, cmd.LegLost) else current - {leg}
        if new == current:
            return  # repeated every tick by a source that holds it
        if len(new) > 8 - MIN_LEGS:  # before anything changes; the pattern search itself runs when standing
            raise ValueError(f"{len(new)} legs lost; at most {8 - MIN_LEGS} can be (a statically stable gait needs {MIN_LEGS} legs)")
        self._lost_request = None if new == frozenset(self.lost_legs) else new
        if self.mode == "single":
            self._single_request = None
            self._release_leg()

    def _power(self, on: bool) -> None:
        if not on:
            self.mode, self.twist, self.target_twist = "limp", np.zeros(3), np.zeros(3)
            self._single = self._single_request = None
        elif self.mode == "limp":  # stand up from lying: sit pose, then the height slews up
            self.mode = "stand"
            self.feet = self.neutral.copy()
            self.height_m = self.params.lying_height_m
            self.lean = np.zeros(2)
            self.in_stance[:] = True

    def _request_leg(self, c: cmd.LegJoints | cmd.LegFoot) -> None:
        if not (isinstance(c.leg, (int, np.integer)) and 0 <= int(c.leg) < 8):
            raise ValueError(f"leg must be 0..7 (L1 L2 L3 L4 R1 R2 R3 R4), got {c.leg!r}")
        if self.lost[int(c.leg)]:
            raise ValueError(f"leg {cmd.LEG_NAMES[int(c.leg)]} is lost (folded); send LegRestored({int(c.leg)}) first")
        kind = "joints" if isinstance(c, cmd.LegJoints) else "foot"
        target = cmd.as_vector3(c.q3 if kind == "joints" else c.xyz_body, kind)
        self.target_twist = np.zeros(3)
        leg = int(c.leg)
        if self.mode == "single" and self._single is not None and self._single[0] == leg:
            if kind == "joints" and self._single[1] != kind:
                self._single_q = self.q[leg].copy()
            self._single = (leg, kind, target)
            return
        self._single_request = (leg, kind, target)
        self._release_leg()

    def _release_leg(self) -> None:
        """Leave single-leg mode: the driven leg swings back to neutral (mode recover)."""
        if self.mode == "single" and self._single is not None:
            legs = np.zeros(8, dtype=bool)
            legs[self._single[0]] = True
            self._start_recover(legs)
            self._single = None

    def _start_recover(self, legs: np.ndarray) -> None:
        """Mode recover: the ``legs`` (8,) bool swing from where they are down to neutral."""
        self.mode, self._recover_t, self._recover_legs = "recover", 0.0, legs.copy()
        self._lift_xy[legs] = self.feet[legs, :2]
        self._lift_z[legs] = self.feet[legs, 2]

    def _set_pattern(self, name: str) -> None:
        """Make ``name`` the pattern of the intact robot; while legs are lost the re-phased one stays in force."""
        self._base_pattern = name
        if self.lost.any():
            self.fault = self._fault_for(frozenset(self.lost_legs))
            self.pattern = self.fault.pattern
            self.cycle_time_s, self.duty = self.pattern.cycle_time_s, self.pattern.duty_factor
            self._leg_duty = self._stride_scale = None
        elif name == CUSTOM and self._custom is not None:
            self.fault = None
            c = self._custom
            self.cycle_time_s = self.params.cycle(name)[0]
            self.pattern = custom_pattern(c.offsets, c.mean_duty, self.cycle_time_s)
            self._leg_duty, self._stride_scale = np.array(c.duty), np.array(c.stride_scale)
            self.duty = float(self._leg_duty.max())  # the longest stance sets the stride and swing-speed limits
        else:
            self.fault = None
            self.pattern = pattern(name)
            self.cycle_time_s, self.duty = self.params.cycle(name)
            self._leg_duty = self._stride_scale = None
        if self.params.heading_trim:  # the heading trim is an overlay on whatever stroke the pattern has
            base = np.ones(8) if self._stride_scale is None else self._stride_scale
            self._stride_scale = base * trim_scale(self.params.heading_trim)

    def _one_side(self, lost) -> tuple[np.ndarray, GaitParams]:
        """(neutral, params) for the lost set: the base ones, or for three legs of one side the dynamic wave's."""
        if one_side(lost) is None:
            return self._base_neutral, self._base_params
        return one_side_neutral(self.geom, self._base_neutral, lost), one_side_params(self._base_params)

    def _fault_for(self, lost: frozenset[int]) -> FaultPattern:
        if one_side(lost) is not None:
            return one_side_pattern(lost, self.neutral[:, :2], self._limits(True), self.reach)
        return fault_pattern(lost, self.neutral[:, :2], self.params.fault_swing_time_s, self._limits(True), self.reach)

    def _limits(self, lost: bool) -> GaitParams:
        """The params whose limits bound the twist: a re-phased pattern swings at ``fault_max_swing_speed_mps``."""
        p = self.params
        if not lost or p.fault_max_swing_speed_mps == p.max_swing_speed_mps:
            return p
        if self._fault_limits is None or self._fault_limits[0] is not p:
            self._fault_limits = (p, replace(p, max_swing_speed_mps=p.fault_max_swing_speed_mps))
        return self._fault_limits[1]

    def _take_lost(self, new: frozenset[int]) -> None:
        """Standing: fold the newly lost legs (from where they are), put restored ones down at neutral."""
        mask = ~working_legs(new)
        newly, restored = mask & ~self.lost, self.lost & ~mask
        self._fold_q[newly] = self.q[newly]
        self.lost = mask
        self.neutral, self.params = self._one_side(self.lost_legs)
        self._set_pattern(self._base_pattern)
        self._schedule_key = None
        if restored.any():
            self._start_recover(restored)

    def _fold(self, dt: float) -> None:
        """Lost legs slew to the folded pose at the single-leg joint speed."""
        step = self.params.joint_speed_rad_s * dt
        target = self._fold_targets()
        self._fold_q[self.lost] += np.clip(target[self.lost] - self._fold_q[self.lost], -step, step)

    def _fold_targets(self) -> np.ndarray:
        """(8, 3) the pose each lost leg is held in: folded, or for a dragging leg trailing the walk (gait/lost_legs.py)."""
        fold = folded_q(self.geom)
        target = np.tile(fold, (8, 1))
        drag = self.dragging & self.lost
        if drag.any():
            v = self.target_twist[:2] if self.target_twist[:2].any() else self.twist[:2]
            heading = float(np.arctan2(v[1], v[0])) if np.hypot(v[0], v[1]) > 1e-3 else None
            for leg in np.flatnonzero(drag).tolist():
                target[leg] = drag_q(self.geom, leg, fold, heading)
        return target

    def _folded(self) -> bool:
        return bool(np.all(np.abs(self._fold_q[self.lost] - self._fold_targets()[self.lost]) < 1e-6))

    def shift_schedule(self) -> ShiftSchedule:
        """The body shift planned over the cycle (gait/body.py) for the executed twist while walking (the target's
        before), so a speed ramp is planned at the stride it takes; recomputed when that twist moves by a step."""
        p = self.params
        twist = self.twist if self.mode in ("walk", "stopping") else self._limited_target()  # the stride the feet take now
        ahead = np.round(twist / _SCHEDULE_TWIST_STEP) * _SCHEDULE_TWIST_STEP  # replanned per step of it, not per tick
        key = (ahead.tobytes(), self.lost.tobytes(), self.duty, self.cycle_time_s, p.max_body_shift_m, p.body_shift_speed_mps)
        if key != self._schedule_key:
            self._schedule = shift_schedule(self.pattern.offsets, self.duty, self.cycle_time_s, ~self.lost, self.neutral[:, :2],
                                            ahead, p.swing_end_velocity_frac, p.max_body_shift_m, p.body_shift_speed_mps,
                                            reach=self.reach, counted_down=self._counted_down())
            self._schedule_key = key
        return self._schedule

    def _counted_down(self) -> np.ndarray | None:
        """Three legs of one side lost: the side's last leg counts as support in the body-shift plan (its swing cannot be
        made statically stable, gait/lost_legs.py), so the plan keeps the margin over the rest of the cycle."""
        if self.fault is None or one_side(self.lost_legs) is None:
            return None
        return np.arange(8) == self.fault.order[0]

    def _slew_shift(self, dt: float) -> None:
        """The body shift follows its schedule while walking with lost legs, its entry goal before, else returns to 0."""
        if self.lost.any() and self.mode in ("walk", "stopping"):
            goal = shift_at(self.phi, self.shift_schedule())
        elif self.lost.any() and self.mode == "stand" and self._entry_phi is not None:
            goal = self._shift_goal
        elif self._custom is not None and not self.lost.any() and self.mode in ("walk", "stopping"):
            goal = np.array(self._custom.body_shift_m)
        else:
            goal = np.zeros(2)
        self.shift = slew_point(self.shift, goal, 2.0 * self.params.body_shift_speed_mps, dt)  # the schedule moves at half this

    def _update_margin(self) -> None:
        """The static stability margin of this tick: the body origin over the feet that support it."""
        if self.mode == "limp":
            self.stability_margin_m = float("nan")
            return
        support = ~self.lost
        if self.mode in ("walk", "stopping"):
            support &= self.in_stance
        elif self.mode == "single" and self._single is not None:
            support[self._single[0]] = False
        elif self.mode == "recover":
            support &= ~self._recover_legs
        self.stability_margin_m = stability_margin(self.shift, self.feet[support, :2])

    # ---- slews --------------------------------------------------------------------------------
    def _slew_posture(self, dt: float) -> None:
        p = self.params
        height, roll, pitch = self._posture_target.tolist()
        if height != self.height_m:
            step = p.height_rate_mps * dt
            self.height_m += min(max(height - self.height_m, -step), step)
        if [roll, pitch] != self.lean.tolist():
            self.lean += np.clip(self._posture_target[1:] - self.lean, -p.lean_rate_rad_s * dt, p.lean_rate_rad_s * dt)

    def _limited_target(self) -> np.ndarray:
        """The target twist within the limits of the current pattern (gait/limits.py)."""
        return self._targets()[0]

    def _targets(self) -> tuple[np.ndarray, np.ndarray]:
        """(limited target twist (3,), touch-down points (8, 2)), recomputed only when what they depend on changes.

        Keyed on values, not on events: a caller may also set ``duty``, ``cycle_time_s`` or ``params`` directly.
        """
        p, d, T = self._limits(self.fault is not None), self.duty, self.cycle_time_s
        wanted = self._wanted_twist()
        key = (*wanted.tolist(), d, T, p.max_speed_mps, p.max_yaw_rate_rad_s, p.max_stride_m, p.max_swing_speed_mps)
        if key != self._targets_key:
            ahead = limit_twist(wanted, self.neutral[:, :2], d, T, p)
            if self._stride_scale is None:
                touch = touchdown_targets(self.neutral[:, :2], ahead, d * T)  # stance centred on neutral
            else:  # each leg's own stance time and stroke
                duty = d if self._leg_duty is None else self._leg_duty
                touch = touchdown_targets(self.neutral[:, :2], ahead, (duty * self._stride_scale * T)[:, None])
            ahead.flags.writeable = touch.flags.writeable = False  # shared between ticks
            self._targets_key, self._targets_value = key, (ahead, touch)
        return self._targets_value

    def _wanted_twist(self) -> np.ndarray:
        """The target twist, or zero while a change of the lost legs waits for the robot to stand."""
        return self.target_twist if self._lost_request is None else _ZERO_TWIST

    def _slew_twist(self, dt: float) -> None:
        want = self._limited_target() if self.mode in ("walk", "stopping") else _ZERO_TWIST
        self.twist = slew_twist(self.twist, want, dt, self.params)
        walking = self._wanted_twist().any()
        if self.mode == "walk" and not walking:
            self.mode = "stopping"
        elif self.mode == "stopping" and walking:
            self.mode = "walk"

    # ---- walking ------------------------------------------------------------------------------
    def _from_stand(self) -> None:
        if self._lost_request is not None:
            self._take_lost(self._lost_request)
            self._lost_request = None
            self._entry_phi = None
            if self.mode != "stand":
                return
        if self._single_request is not None:
            self._single, self._single_request = self._single_request, None
            self._single_q = self.q[self._single[0]].copy()
            self.mode = "single"
            self._entry_phi = None
        elif not self.target_twist.any():
            self._entry_phi = None
        elif abs(self._posture_target[0] - self.height_m) < 0.002:
            if self.lost.any():  # fold first, then shift the body to where the schedule starts, then walk
                if not self._folded():
                    return
                if self._entry_phi is None:
                    self._entry_phi = self._entry_phase(np.zeros(8, dtype=bool))
                    self._shift_goal = shift_at(self._entry_phi, self.shift_schedule())
                if np.abs(self.shift - self._shift_goal).max() > 1e-4:
                    return
                self.phi, self._entry_phi = self._entry_phi, None
            else:
                self.phi = self._entry_phase(np.zeros(8, dtype=bool))
            self.phases = leg_phases(self.phi - 1e-9, self.pattern.offsets)  # legs in swing lift on the first tick
            d = self.duty if self._leg_duty is None else self._leg_duty
            self.phases = np.where(self.phases >= d, d - 1e-9, self.phases)
            self.mode = "walk"

    def _walk(self, dt: float) -> None:
        """One walking tick. Stance moves all eight legs at once and writes back under the mask (np.copyto);
        the few swing feet are evaluated leg by leg in floats: on arrays this small, numpy costs per call."""
        T, d = self.cycle_time_s, (self.duty if self._leg_duty is None else self._leg_duty)
        old = self.phases
        self.phi = (self.phi + dt / T) % 1.0
        p = leg_phases(self.phi, self.pattern.offsets)
        work = ~self.lost  # lost legs neither land, stand nor lift
        swinging = ~self.in_stance & work
        targets = self._targets()[1]  # touch down where the twist is heading (8, 2)
        # touch-down: the swing phase wrapped past 1
        down = swinging & (p < old)
        if down.any():
            self.feet[down, :2] = targets[down]
            self.feet[down, 2] = self.neutral[down, 2]
            swinging &= ~down
        crossing = (old < d) & (p >= d) & work
        # pattern switch at a moment with every foot down
        if self._pending_pattern is not None and not swinging.any():
            self._set_pattern(self._pending_pattern)
            self._pending_pattern = None
            T, d = self.cycle_time_s, (self.duty if self._leg_duty is None else self._leg_duty)
            self.phi = self._entry_phase(down)
            p = leg_phases(self.phi, self.pattern.offsets)
            crossing = (p >= d) & work
            targets = self._targets()[1]  # the new pattern's limits
        # stance feet move with the ground
        planted = ~swinging & work
        moved = stance_step(self.feet[:, :2], self.twist, dt)
        if self._stride_scale is not None:  # a custom leg strokes faster or slower than the body moves
            moved = self.feet[:, :2] + self._stride_scale[:, None] * (moved - self.feet[:, :2])
        np.copyto(self.feet[:, :2], moved, where=planted[:, None])
        self._roll_feet(planted)
        # lift-off (a stopping foot already at neutral stays down; too short a swing waits a cycle)
        lift = planted & crossing & ~down & ((1.0 - p) >= _MIN_SWING * (1.0 - d))
        if lift.any():
            if self.mode == "stopping" and not self.twist.any():
                lift &= np.linalg.norm(self.feet[:, :2] - self.neutral[:, :2], axis=1) > self.params.settle_tol_m
            self._lift_xy[lift] = self.feet[lift, :2]
            self._lift_v[lift] = self.params.swing_end_velocity_frac * foot_velocity(self.feet[lift, :2], self.twist)
            if self._stride_scale is not None:
                self._lift_v[lift] *= self._stride_scale[lift, None]
            self._lift_z[lift] = self.neutral[lift, 2]
            self._lift_phase[lift] = p[lift]
            swinging |= lift
        # swing feet along their curves
        legs = np.flatnonzero(swinging).tolist()
        if legs:
            v1 = self.params.swing_end_velocity_frac * foot_velocity(targets, self.twist)
            if self._stride_scale is not None:
                v1 = v1 * self._stride_scale[:, None]
            v1 = v1.tolist()
            lift_xy, lift_v, lift_phase = self._lift_xy.tolist(), self._lift_v.tolist(), self._lift_phase.tolist()
            phase, touch, ground_z = p.tolist(), targets.tolist(), self.neutral[:, 2].tolist()
            for i in legs:
                span = 1.0 - lift_phase[i]  # of the cycle, from lift-off to touch-down
                s = (phase[i] - lift_phase[i]) / span if phase[i] >= lift_phase[i] else 1.0
                x, y = hermite5_point(lift_xy[i], lift_v[i], touch[i], v1[i], span * T, s)
                self.feet[i] = (x, y, ground_z[i] + swing_height(s, self.params.step_height_m))
        self.phases, self.in_stance = p, ~swinging & work
        if self.mode == "stopping" and not self.twist.any() and not swinging.any():
            settled = np.linalg.norm(self.feet[:, :2] - self.neutral[:, :2], axis=1) <= self.params.settle_tol_m
            if settled[work].all():
                self.mode = "stand"

    def _roll_feet(self, planted: np.ndarray) -> None:
        """Rolling of the ball feet: a ball turning by d(alpha) moves its centre by -r d(alpha) along the leg.

        alpha = q_femur + q_tibia is the tibia's pitch in the leg plane; without this the body
        walks faster or slower than commanded by the feet's rolling (in the twin at 0.1 m/s: 6 % too
        fast without, 3.5 % with it).
        """
        if not planted.any() or self.params.foot_ball_m <= 0:
            return
        legs = np.flatnonzero(planted)  # leg_ik works leg by leg: solve only these
        geom = self.geom._replace(mount=self.geom.mount[legs], yaw=self.geom.yaw[legs])
        q_new, _ = leg_ik(geom, feet_in_body(self.feet[legs], self.body_pose))
        d_alpha = (q_new[:, 1] + q_new[:, 2]) - (self.q[legs, 1] + self.q[legs, 2])
        heading = geom.yaw + q_new[:, 0]
        shift = -self.params.foot_ball_m * d_alpha  # (n,) [m] along the leg
        self.feet[legs, 0] += shift * np.cos(heading)
        self.feet[legs, 1] += shift * np.sin(heading)

    def _entry_phase(self, just_down: np.ndarray) -> float:
        return entry_phase(self.pattern, self.duty, self.cycle_time_s, self.feet[:, :2], self.neutral[:, :2],
                           self._limited_target(), self.params.swing_end_velocity_frac, just_down, legs=~self.lost)

    # ---- one leg ------------------------------------------------------------------------------
    def _drive_single(self, dt: float) -> None:
        leg, kind, target = self._single
        if kind == "joints":  # joint slew; the foot follows by FK
            step = self.params.joint_speed_rad_s * dt
            self._single_q = self._single_q + np.clip(np.clip(target, self.geom.lower, self.geom.upper) - self._single_q, -step, step)
            q = self.q.copy()
            q[leg] = self._single_q
            self.feet[leg] = feet_in_walk(foot_positions(self.geom, q)[leg : leg + 1], self.body_pose)[0]
        else:  # straight-line foot slew towards the body-frame target
            goal = feet_in_walk(target[None, :], self.body_pose)[0]
            self.feet[leg] = slew_point(self.feet[leg], goal, self.params.leg_speed_mps, dt)

    def _recover(self, dt: float) -> None:
        """The released (or restored) legs swing back to neutral in one nominal swing time, then the robot stands."""
        self._recover_t += dt
        s = min(self._recover_t / ((1.0 - self.duty) * self.cycle_time_s), 1.0)
        for leg in np.flatnonzero(self._recover_legs).tolist():
            start = np.array([*self._lift_xy[leg], self._lift_z[leg]])
            self.feet[leg] = return_swing(start, self.neutral[leg], s, self.params.step_height_m)
        if s >= 1.0:
            work = ~self.lost
            self.feet[work] = self.neutral[work]
            self.in_stance[work] = True
            self.mode = "stand"

    # ---- output -------------------------------------------------------------------------------
    def _solve(self) -> None:
        self.foot_targets = feet_in_body(self.feet, self.body_pose)
        q, ok = leg_ik(self.geom, self.foot_targets)
        if self.mode == "single" and self._single is not None and self._single[1] == "joints":
            q[self._single[0]] = self._single_q
            ok[self._single[0]] = True
        if self.lost.any():  # held folded: the joints are the command, the foot follows by FK
            lost = self.lost
            q[lost], ok[lost] = self._fold_q[lost], True
            self.foot_targets[lost] = foot_positions(self.geom, q)[lost]
            self.feet[lost] = feet_in_walk(self.foot_targets[lost], self.body_pose)
        self.ik_clamped_ticks += len(ok) - int(np.count_nonzero(ok))
        self.q = q


def trim_scale(trim: float) -> np.ndarray:
    """Per-leg stance stroke scale (8,) of a heading trim: left legs (L1..L4) 1 - trim, right legs (R1..R4) 1 + trim.

    The right feet then push the ground back faster than the left ones: the body yaws left (CCW,
    positive in ROS) by about trim x speed / half the track, while the feet slip by the difference.
    """
    return np.concatenate([np.full(4, 1.0 - trim), np.full(4, 1.0 + trim)])


def _placed(geom: LegGeometry, neutral: np.ndarray, custom) -> np.ndarray:
    """Neutral feet (8, 3) moved out from (radius) and around (angle) their coxa axes by the custom placement."""
    rel = neutral[:, :2] - geom.mount[:, :2]
    radius = np.hypot(rel[:, 0], rel[:, 1]) + np.asarray(custom.radius_offset_m)
    angle = np.arctan2(rel[:, 1], rel[:, 0]) + np.radians(custom.angle_offset_deg)
    out = neutral.copy()
    out[:, 0] = geom.mount[:, 0] + radius * np.cos(angle)
    out[:, 1] = geom.mount[:, 1] + radius * np.sin(angle)
    return out
