"""Online odometry scale calibration: how far the odometry over- or under-reports, learned from the matches.

Where scan matching is degenerate (a featureless corridor's axis) the estimate keeps the odometry's
component (local_slam.py), so a systematic odometry error goes straight into the trajectory: a gait
that under-reports forward motion by 3 % puts the far end of a 60 m corridor 1.8 m short. Where
matching is well constrained the matches measure that error. This keeps a per-axis scale (body x, y,
heading) of the odometry increment, fitted by least squares over recent well-constrained increments
(the scale part of simultaneous calibration, localisation and mapping; Kümmerle et al. 2012, Censi
et al. 2013), and the prediction uses the calibrated increment. Old evidence of an axis fades as new
evidence of that axis comes in (per metre walked, per radian turned: a change of floor is followed). Only increments
between two consecutive scans that both constrain the axis count (the first match after a degenerate
stretch corrects the stretch's error, which is no evidence of one increment's scale); they are summed
into segments of half a metre (0.3 rad) so neither one match's noise nor the odometry's biases the
fit; heading counts only on scans that turn (a heading drift per metre walked is no scale error,
and matching takes it out); each match's residual is clipped (one bad match cannot drag the
scale); nothing is corrected before ``min_support_m`` of evidence, never by more than ``max_correction``.
"""

from __future__ import annotations

import math

import numpy as np


class OdometryScale:
    """Per-axis scale of the odometry increment (body x [m], y [m], heading [rad]) from matched increments."""

    def __init__(self, decay_m: float, min_support_m: float, min_support_rad: float, max_correction: float,
                 residual_clip_m: float = 0.02, residual_clip_rad: float = 0.02, segment_m: float = 0.5,
                 segment_rad: float = 0.3, min_turn_rad: float = 0.02) -> None:
        self.decay_m = decay_m
        self.min_support = np.array([min_support_m, min_support_m, min_support_rad])
        self.max_correction = max_correction
        self.clip = np.array([residual_clip_m, residual_clip_m, residual_clip_rad])
        self.sxx = np.zeros(3)  # sum of w o^2 per axis
        self.sxm = np.zeros(3)  # sum of w o m
        self.support = np.zeros(3)  # sum of w |o|: the evidence [m, m, rad]
        self.segment = np.array([segment_m, segment_m, segment_rad])
        self.min_turn_rad = min_turn_rad  # per scan: slower turns count nothing for the heading scale
        self._prev_ok = np.zeros(3, dtype=bool)
        self._seg_o, self._seg_m, self._seg_travel = np.zeros(3), np.zeros(3), np.zeros(3)
        self.updates = 0  # segments fitted

    @property
    def factors(self) -> np.ndarray:
        """(3,) scale applied to the odometry increment per axis (1 where the evidence is too thin)."""
        out = np.ones(3)
        ok = (self.support >= self.min_support) & (self.sxx > 0)
        out[ok] = np.clip(self.sxm[ok] / self.sxx[ok], 1.0 - self.max_correction, 1.0 + self.max_correction)
        return out

    def apply(self, odom_increment: np.ndarray) -> np.ndarray:
        """The odometry increment (3,) (body frame of the previous pose) with the learned scales."""
        return np.asarray(odom_increment, dtype=float) * self.factors

    def update(self, odom_increment: np.ndarray, match_increment: np.ndarray, constrained: np.ndarray) -> None:
        """Add one scan's raw odometry increment and matched increment (3,), body frame of the previous pose.

        constrained (3,) bool: this scan's match pins down body x, y, heading (degeneracy.constrained_axes).
        An axis counts only if the previous scan constrained it too. Per axis, consecutive increments are
        summed into segments of at least ``segment`` (the model m = s o holds for sums too): the fit sees
        long baselines, so neither one match's noise nor the odometry's own noise biases it.
        """
        o = np.asarray(odom_increment, dtype=float)
        m = np.asarray(match_increment, dtype=float)
        ok = np.asarray(constrained, dtype=bool)
        use = ok & self._prev_ok
        self._prev_ok = ok.copy()
        predicted = o * self.factors
        m = predicted + np.clip(m - predicted, -self.clip, self.clip)
        # heading: only scans that turn (walking straight, the odometry's heading drift per metre is no
        # scale error; matching takes it out), the others neither extend nor break the segment
        add = use.copy()
        add[2] &= abs(o[2]) >= self.min_turn_rad
        self._seg_o = np.where(use, self._seg_o + np.where(add, o, 0.0), 0.0)
        self._seg_m = np.where(use, self._seg_m + np.where(add, m, 0.0), 0.0)
        # the evidence ages per metre walked (x, y) and per radian turned (heading)
        travel = np.where(add, [math.hypot(o[0], o[1]), math.hypot(o[0], o[1]), abs(o[2])], 0.0)
        self._seg_travel = np.where(use, self._seg_travel + travel, 0.0)
        done = use & (np.abs(self._seg_o) >= self.segment)
        if not done.any():
            return
        # old evidence of an axis fades as new evidence of that axis comes in (per metre walked): an axis
        # without new evidence (a corridor's axis) keeps its scale however far the stretch goes
        forget = np.exp(-self._seg_travel[done] / self.decay_m) if self.decay_m > 0 else 1.0
        so, sm = self._seg_o[done], self._seg_m[done]
        self.sxx[done] = forget * self.sxx[done] + so**2
        self.sxm[done] = forget * self.sxm[done] + so * sm
        self.support[done] = forget * self.support[done] + np.abs(so)
        self._seg_o[done] = self._seg_m[done] = self._seg_travel[done] = 0.0
        self.updates += 1
