"""spider/GaitTune-v0: start from the walking gait engine and learn residuals on its parameters and targets."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
from gymnasium import utils

from gait.commands import Posture, Walk
from gait.engine import GaitEngine
from gait.params import GaitParams, gait_params_from
from spider.errors import ConfigError
from spider_sim.envs.base import SpiderEnv

ACTION_MODES = ("both", "params", "joints")
FOLDED_FAULT_KINDS = ("missing", "limp")  # lost_legs="faulty" folds the legs with these faults
PARAM_NAMES = ("cycle_time_s", "duty_factor", "step_height_m", "body_height_m", "roll_rad", "pitch_rad")


class GaitTuneEnv(SpiderEnv, utils.EzPickle):
    r"""
    ## Description
    The spider twin of spider/Walk-v0 (same physics, servo path, rewards, episode end and rendering:
    see ``WalkEnv``'s docstring), driven by the gait engine (``gait.GaitEngine``) walking a constant
    body twist command. Each step the action adds residuals to the engine's parameters (cycle time,
    duty factor, step height, posture) and/or to the joint targets it outputs; the zero action is
    exactly the engine's gait, so experiments start from a walking robot instead of from scratch.
    The engine ticks at the env's dt (10 ms at frame_skip 5).

    ## Action Space
    `Box(-1, 1, (n,), float32)`, n = 30 (`action_mode="both"`), 6 (`"params"`) or 24 (`"joints"`).
    Parameter residuals come first (absent in "joints" mode), each scaled by its range argument:

    | Num       | Residual                                        | Scale argument              | Default | Unit |
    |-----------|-------------------------------------------------|-----------------------------|---------|------|
    | 0         | cycle time (>= `min_cycle_time_s`)              | `cycle_time_range_s`        | 0.3     | s    |
    | 1         | duty factor (clipped to [0.3, 0.95])            | `duty_factor_range`         | 0.15    | -    |
    | 2         | step height (>= 0)                              | `step_height_range_m`       | 0.02    | m    |
    | 3         | body height (posture, slewed by the engine)     | `body_height_range_m`       | 0.03    | m    |
    | 4         | body roll (posture)                             | `lean_range_rad`            | 0.15    | rad  |
    | 5         | body pitch (posture)                            | `lean_range_rad`            | 0.15    | rad  |
    | 6-29      | joint target residuals, leg order L1..R4 x (coxa, femur, tibia) | `joint_residual_range_rad` | 0.2 | rad |

    The final targets go through the servo layer as in Walk-v0 (clamped to the joint limits).
    A cycle time or duty factor change takes effect at once on the phase clock (a duty factor
    jumping past a leg's phase makes that leg skip a lift-off); posture changes slew at the engine's
    height and lean rates (while standing, walking starts only once the height has settled).

    ## Observation Space
    Walk-v0's 91 state entries and the last action (n), then (``observation_structure`` order;
    ``observation_parts="robot"`` keeps `joint_targets`, `last_action` and these four, all known on the robot):

    | Part            | Size | Observation                                                               |
    |-----------------|------|---------------------------------------------------------------------------|
    | `gait_phase`    | 2    | sin, cos of 2 pi phi, phi the engine's cycle phase                        |
    | `gait_params`   | 6    | effective cycle time [s], duty factor, step height [m], body height target [m], roll, pitch [rad] |
    | `gait_targets`  | 24   | the engine's joint targets before the joint residuals [rad]               |
    | `gait_stance`   | 8    | 1 where the engine has the foot in stance                                 |

    ## Rewards, Starting State, Episode End
    As Walk-v0. ``target_heading_rad`` defaults to 0 (+x): set it to the command's direction when
    commanding sideways or backwards. The gait engine is rebuilt at every reset (standing, phase 0).

    ## Info
    Walk-v0's keys plus ``gait_mode`` (stand, walk, ...), ``gait_phase`` and the effective
    ``cycle_time_s``, ``duty_factor``, ``step_height_m``. Here ``stability_margin_m`` is the gait
    engine's margin of the tick (its planned stance feet and body shift, what the robot's stream
    reports; NaN while limp) and ``contact_stability_margin_m`` the twin's, measured as in Walk-v0:
    the two differ when joint residuals or an unmodelled fault move the feet off the plan.

    ## Arguments
    Walk-v0's arguments (``description``, ``world``, ``frame_skip``, reward weights, thresholds,
    ``reset_noise_scale``, rendering) plus:

    | Parameter                   | Type  | Default   | Description                                                  |
    |-----------------------------|-------|-----------|--------------------------------------------------------------|
    | `action_mode`               | str   | `"both"`  | `both`, `params` or `joints` (which residuals the action holds) |
    | `command_vx_mps`            | float | `0.1`     | commanded forward speed [m/s]                                |
    | `command_vy_mps`            | float | `0.0`     | commanded left speed [m/s]                                   |
    | `command_wz_rad_s`          | float | `0.0`     | commanded yaw rate [rad/s]                                   |
    | `pattern`                   | str   | from YAML | tetrapod, ripple or wave                                     |
    | `cycle_time_s`              | float | from YAML | base cycle time of the pattern [s]                           |
    | `duty_factor`               | float | from YAML | base duty factor                                             |
    | `step_height_m`             | float | from YAML | base step height [m]                                         |
    | `body_height_m`             | float | stance    | base body height [m]                                         |
    | `cycle_time_range_s` ... `joint_residual_range_rad` | float | see the action table | residual scales |
    | `min_cycle_time_s`          | float | `0.2`     | shortest cycle time the residual may reach [s]              |
    | `lost_legs`                 | list / str | `None` | legs the engine folds and walks without (`["L3"]`, as the description's `gait: lost_legs`); `"faulty"`: each episode, the legs of its `missing` and `limp` faults (the fault-aware gait) |

    ## Version History
    * v0: initial version.
    """

    def __init__(
        self,
        action_mode: str = "both",
        command_vx_mps: float = 0.1,
        command_vy_mps: float = 0.0,
        command_wz_rad_s: float = 0.0,
        pattern: str | None = None,
        cycle_time_s: float | None = None,
        duty_factor: float | None = None,
        step_height_m: float | None = None,
        body_height_m: float | None = None,
        cycle_time_range_s: float = 0.3,
        duty_factor_range: float = 0.15,
        step_height_range_m: float = 0.02,
        body_height_range_m: float = 0.03,
        lean_range_rad: float = 0.15,
        joint_residual_range_rad: float = 0.2,
        min_cycle_time_s: float = 0.2,
        lost_legs: str | list[str] | tuple[str, ...] | None = None,
        **kwargs: Any,
    ):
        utils.EzPickle.__init__(
            self, action_mode, command_vx_mps, command_vy_mps, command_wz_rad_s, pattern, cycle_time_s, duty_factor,
            step_height_m, body_height_m, cycle_time_range_s, duty_factor_range, step_height_range_m,
            body_height_range_m, lean_range_rad, joint_residual_range_rad, min_cycle_time_s, lost_legs, **kwargs,
        )
        if action_mode not in ACTION_MODES:
            raise ConfigError(f"unknown action_mode '{action_mode}'; choose one of: {', '.join(ACTION_MODES)}")
        self.action_mode = action_mode
        self._n_params = 0 if action_mode == "joints" else len(PARAM_NAMES)
        self._n_joints = 0 if action_mode == "params" else 24
        self.action_dim = self._n_params + self._n_joints
        self.command = Walk(float(command_vx_mps), float(command_vy_mps), float(command_wz_rad_s))
        self._overrides = {"pattern": pattern, "cycle_time_s": cycle_time_s, "duty_factor": duty_factor, "step_height_m": step_height_m}
        self._body_height_m = body_height_m
        self._param_scale = np.array([cycle_time_range_s, duty_factor_range, step_height_range_m, body_height_range_m, lean_range_rad, lean_range_rad], dtype=float)
        self._joint_scale = float(joint_residual_range_rad)
        self._min_cycle_time_s = float(min_cycle_time_s)
        if isinstance(lost_legs, str) and lost_legs != "faulty":
            raise ConfigError(f"GaitTune-v0: lost_legs must be a list of leg names or 'faulty', got {lost_legs!r}")
        self._lost_legs = lost_legs
        super().__init__(**kwargs)
        self._task_reset()  # base_params, engine, _effective, _gait_q

    # -- gait parameters ----------------------------------------------------------------------
    def _base_params(self) -> GaitParams:
        raw = dict(self.desc.gait_defaults)
        own = raw.get("pattern", "tetrapod")
        chosen = self._overrides["pattern"] or own
        if chosen != own:  # the YAML's top-level timing belongs to its own pattern, not the chosen one
            timing = {k: raw.pop(k) for k in ("cycle_time_s", "duty_factor") if k in raw}
            patterns = {name: dict(v) for name, v in dict(raw.get("patterns") or {}).items()}
            patterns[own] = {**patterns.get(own, {}), **timing}
            raw["patterns"] = patterns
        raw.update({k: v for k, v in self._overrides.items() if v is not None})
        if self._lost_legs == "faulty":  # the fault-aware gait: fold the legs this episode's damage disables
            raw["lost_legs"] = sorted({f.leg for f in self.faults if f.kind in FOLDED_FAULT_KINDS})
        elif self._lost_legs is not None:
            raw["lost_legs"] = list(self._lost_legs)
        height = self.desc.stance_body_height_m if self._body_height_m is None else float(self._body_height_m)
        try:
            return gait_params_from(raw, self.desc.stance_foot_radius_m, height, self.desc.foot_radius_m)
        except ValueError as exc:
            raise ConfigError(f"GaitTune-v0: {exc}") from exc

    def _nominal(self) -> np.ndarray:
        """(6,) base cycle time, duty factor, step height, body height, roll, pitch."""
        p = self.base_params
        cycle_s, duty = p.cycle(p.pattern)
        return np.array([cycle_s, duty, p.step_height_m, p.body_height_m, 0.0, 0.0])

    def _apply_params(self, residual: np.ndarray) -> Posture | None:
        """Set the engine's timing and step height; returns a Posture command when the posture changed."""
        v = self._nominal() + residual * self._param_scale
        v[0] = max(v[0], self._min_cycle_time_s)
        v[1] = float(np.clip(v[1], 0.3, 0.95))
        v[2] = max(v[2], 0.0)
        v[3] = max(v[3], 0.03)
        e = self.engine  # e.params is the engine's own copy: base_params stays the base of every residual
        e.cycle_time_s, e.duty, e.params.step_height_m = float(v[0]), float(v[1]), float(v[2])
        changed = bool(np.any(np.abs(v[3:] - self._effective[3:]) > 1e-9))
        self._effective = v
        return Posture(float(v[3]), float(v[4]), float(v[5])) if changed else None  # slewed by the engine

    # -- the task -----------------------------------------------------------------------------
    def _targets(self, action: np.ndarray) -> np.ndarray:
        posture = self._apply_params(action[: self._n_params]) if self._n_params else None
        self._gait_q = self.engine.step(posture, self.dt)  # None: the engine keeps walking the command
        q = self._gait_q
        if self._n_joints:
            q = q + self._joint_scale * action[self._n_params :].reshape(8, 3)
        return q

    def _task_reset(self) -> np.ndarray:
        self.base_params = self._base_params()
        self.engine = GaitEngine(self.desc.geometry(), copy.deepcopy(self.base_params))  # its own, see _apply_params
        self.engine.step(self.command, 0.0)
        self._effective = self._nominal()
        self._gait_q = self.engine.q.copy()
        return np.zeros(self.action_dim)

    def _task_structure(self) -> dict[str, int]:
        return {"gait_phase": 2, "gait_params": 6, "gait_targets": 24, "gait_stance": 8}

    def _task_observation(self, out: np.ndarray) -> None:
        phi = 2 * math.pi * self.engine.phi
        out[0], out[1] = math.sin(phi), math.cos(phi)
        out[2:8] = self._effective
        out[8:32] = self._gait_q.ravel()
        out[32:40] = self.engine.in_stance

    def _margins(self) -> dict[str, float]:
        """``stability_margin_m``: the engine's margin of this tick (its planned stance feet and body shift, as the
        robot's stream reports it; NaN while limp); ``contact_stability_margin_m``: the twin's, as in Walk-v0."""
        return {**super()._margins(), "stability_margin_m": float(self.engine.stability_margin_m)}

    def _task_info(self) -> dict[str, Any]:
        return {
            "gait_mode": self.engine.mode,
            "gait_phase": float(self.engine.phi),
            "cycle_time_s": float(self._effective[0]),
            "duty_factor": float(self._effective[1]),
            "step_height_m": float(self._effective[2]),
        }
