"""The envs' twin: a SimRobot whose physics an env step advances in one compiled call.

An env step is ``frame_skip`` physics steps, and its energy reward needs each step's servo
power sum |tau w|. Stepping through ``SimRobot.sleep_until`` once per physics step, as the
robot's contract does, costs about as much Python as the physics itself (five binding calls,
five ``mj_kinematics``, five numpy reductions per env step). ``EnvTwin.advance`` runs the same
steps in a numba kernel that calls the bindings' own libmujoco (as spider_sim/lidar_kernel.py
does for the lidar): the pending target latches at the start of a 50 Hz PWM period exactly as in
``sleep_until`` (same step counter, same condition), each ``mj_step`` is followed by the work
sum, one ``mj_kinematics`` ends the call. So the physics, the servo path and the rewards are
those of SimRobot (tests/test_env_step_values.py holds numbers recorded before this kernel), and
``sleep_until`` still works on the same robot afterwards. Where libmujoco cannot be found, the
plain per-step loop over ``sleep_until`` runs instead.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco
import numba
import numpy as np

from spider_sim.robot import SimRobot


def mujoco_step_functions() -> tuple[object, object] | None:
    """(mj_step, mj_kinematics) as ctypes functions of the bindings' own libmujoco, or None if not found."""
    libs = sorted(Path(mujoco.__file__).parent.glob(f"libmujoco.so.{mujoco.__version__}"))
    if not libs:
        return None
    try:
        lib = ctypes.CDLL(str(libs[0]))
        step, kinematics = lib.mj_step, lib.mj_kinematics
    except (OSError, AttributeError):
        return None
    for f in (step, kinematics):
        f.restype, f.argtypes = None, [ctypes.c_void_p, ctypes.c_void_p]
    return step, kinematics


@numba.njit(cache=True, nogil=True)
def advance_kernel(mj_step, mj_kinematics, model: int, data: int, nsteps: int, step: int, latch: int, pending: np.ndarray,
                   has_pending: bool, ctrl: np.ndarray, ctrl_index: np.ndarray, force: np.ndarray, speed: np.ndarray):
    """``nsteps`` physics steps from step counter ``step``; returns (sum over steps of sum |force * speed|, has_pending).

    Before a step whose counter is a multiple of ``latch``, a pending target is written to
    ``ctrl[ctrl_index]`` (SimRobot.sleep_until's latch). ``force``, ``speed``: the MjData's
    actuator_force and actuator_velocity, as left by each step.
    """
    work = 0.0
    for _ in range(nsteps):
        if has_pending and step % latch == 0:
            for i in range(ctrl_index.size):
                ctrl[ctrl_index[i]] = pending[i]
            has_pending = False
        mj_step(model, data)
        step += 1
        w = 0.0
        for i in range(force.size):
            w += abs(force[i]) * abs(speed[i])
        work += w
    mj_kinematics(model, data)
    return work, has_pending


class EnvTwin(SimRobot):
    """SimRobot without a lidar, plus ``advance``: the env's physics steps in one call."""

    def __init__(self, world=None, description=None, seed: int = 0) -> None:
        super().__init__(world=world, seed=seed, description=description, lidar=False)
        self._functions = mujoco_step_functions()
        self._ctrl_index = np.ascontiguousarray(self.ids.ctrl.ravel())
        self._no_target = np.zeros(self._ctrl_index.size)
        self._kernel = None
        tick0, table = tick_table(self.servo)
        self._tick_base = np.arange(24) - 24 * tick0.ravel()  # flat table index = 24 * tick + this
        self._angle_of_tick = table.ravel()

    def command_joints(self, q: np.ndarray) -> None:
        """SimRobot.command_joints, the ticks turned back into angles by table (``tick_table``)."""
        ticks = self.servo.joints_to_ticks(q)  # validates (NaN raises, nothing changes), clamps, quantises
        self._pending = self._angle_of_tick[24 * ticks.ravel() + self._tick_base].reshape(8, 3)

    def advance(self, nsteps: int) -> float:
        """``nsteps`` physics steps of ``dt`` (targets latching on PWM periods, as ``sleep_until``);
        returns the servos' mechanical work over them [J]."""
        if self._functions is None:
            return self._advance_python(nsteps)
        d = self.data
        pending = self._no_target if self._pending is None else np.ascontiguousarray(self._pending).ravel()
        args = (*self._functions, self.model._address, d._address, int(nsteps), int(self._step), int(self.latch_steps),
                pending, self._pending is not None, d.ctrl, self._ctrl_index, d.actuator_force, d.actuator_velocity)
        if self._kernel is None:
            self._kernel = _direct_entry(args)
        work, still_pending = self._kernel(*args)
        self._step += int(nsteps)
        if not still_pending:
            self._pending = None
        return work * self.dt

    def _advance_python(self, nsteps: int) -> float:
        force, speed, dt = self.data.actuator_force, self.data.actuator_velocity, self.dt
        work = 0.0
        for _ in range(nsteps):
            self.sleep_until((self._step + 1) * dt)
            work += float(np.abs(force).dot(np.abs(speed)))
        return work * dt


def tick_table(servo) -> tuple[np.ndarray, np.ndarray]:
    """(tick0 (8, 3), angle (K, 8, 3)): ``servo.ticks_to_joints(tick0 + k)`` for every tick a command can give.

    ``joints_to_ticks`` keeps the horn angle within [0, actuation range], so its ticks lie between
    those of the two ends. The table is the servo layer's own elementwise function evaluated ahead
    of time, so a lookup equals the call exactly, for a tenth of its numpy operations.
    """
    ends = np.stack([servo.servo_deg_to_ticks(np.zeros_like(servo.range_deg * servo.direction, dtype=float)),
                     servo.servo_deg_to_ticks(np.broadcast_to(servo.range_deg, (8, 3)).astype(float))])
    tick0, tick1 = ends.min(axis=0), ends.max(axis=0)
    k = np.arange(int((tick1 - tick0).max()) + 1)[:, None, None]
    ticks = np.minimum(tick0 + k, tick1)  # (K, 8, 3); past a joint's last tick: repeats it (never looked up)
    return tick0, servo.ticks_to_joints(ticks)


def _direct_entry(args: tuple):
    """The compiled overload's entry point for these argument types: numba's per-call dispatch on
    ctypes function arguments costs more than the steps (see lidar_kernel.direct_entry)."""
    advance_kernel(*args[:4], 0, *args[5:])  # nsteps = 0: compiles or loads the cache, steps nothing
    try:
        return advance_kernel.overloads[tuple(numba.typeof(a) for a in args)].entry_point
    except (AttributeError, KeyError):
        return advance_kernel
