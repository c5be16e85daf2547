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
into segments of half a metre (heading: over each turn of at least 0.3 rad, with the scans on either
side, whose sweeps are smeared by the turn starting or stopping) so neither one match's noise nor the
odometry's biases the fit; walking straight nothing is learned for heading (a heading drift per metre
is no scale error, and matching takes it out); each match's residual is clipped (one bad match cannot drag the
scale); nothing is corrected before ``min_support_m`` of evidence, never by more than ``max_correction``.
"""

from __future__ import annotations

import math

import numpy as np


class OdometryScale:
    """Per-axis scale of the odometry increment (body x [m], y [m], heading [rad]) from matched increments."""

    def __init__(self, decay_m: float, min_support_m: float, min_support_rad: float, max_correction: float,
                 residual_clip_m: float = 0.02, residual_clip_rad: float = 0.05, segment_m: float = 0.5,
                 segment_rad: float = 0.3, min_turn_rad: float = 0.02, heading: bool = True) -> None:
        self.decay_m = decay_m
        self.axes = np.array([True, True, heading])  # heading False: its factor stays 1 (wheel odometry's turns)
        self.min_support = np.array([min_support_m, min_support_m, min_support_rad])
        self.max_correction = max_correction
        self.clip = np.array([residual_clip_m, residual_clip_m, residual_clip_rad])
        self.sxx = np.zeros(3)  # sum of w o^2 per axis
        self.sxm = np.zeros(3)  # sum of w o m
        self.support = np.zeros(3)  # sum of w |o|: the evidence [m, m, rad]
        self.segment = np.array([segment_m, segment_m, segment_rad])
        self.min_turn_rad = min_turn_rad  # per scan: slower turns count nothing for the heading scale
        self._prev_ok = np.zeros(3, dtype=bool)
        self._seg = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]  # x, y: (odometry sum, matched sum, metres) of the open segment
        self._turn = [0.0, 0.0, 0.0, 0]  # heading: (odometry sum, matched sum, radians turned, scans since) of the turn
        self._back: list[tuple[float, float]] = []  # the last two heading increments before a turn
        self.updates = 0  # segments fitted

    @property
    def factors(self) -> np.ndarray:
        """(3,) scale applied to the odometry increment per axis (1 where the evidence is too thin)."""
        out = np.ones(3)
        ok = (self.support >= self.min_support) & (self.sxx > 0) & self.axes
        out[ok] = np.clip(self.sxm[ok] / self.sxx[ok], 1.0 - self.max_correction, 1.0 + self.max_correction)
        return out

    def apply(self, odom_increment: np.ndarray) -> np.ndarray:
        """The odometry increment (3,) (body frame of the previous pose) with the learned scales."""
        return np.asarray(odom_increment, dtype=float) * self.factors

    def update(self, odom_increment: np.ndarray, match_increment: np.ndarray, constrained: np.ndarray) -> None:
        """Add one scan's raw odometry increment and matched increment (3,), body frame of the previous pose.

        constrained (3,) bool: this scan's match pins down body x, y, heading (degeneracy.constrained_axes).
        An axis counts only if the previous scan constrained it too. Consecutive increments are summed
        (the model m = s o holds for sums too), so the fit sees long baselines and neither one match's
        noise nor the odometry's biases it: along x and y into segments of at least ``segment_m``; in
        heading over each turn, from the two scans before it to the two after it (a scan whose sweep
        sees a turn start or stop is smeared by it and matched a degree or two off, until the next).
        """
        o = np.asarray(odom_increment, dtype=float)
        m = np.asarray(match_increment, dtype=float)
        ok = np.asarray(constrained, dtype=bool)
        use = ok & self._prev_ok
        self._prev_ok = ok.copy()
        predicted = o * self.factors
        m = predicted + np.clip(m - predicted, -self.clip, self.clip)
        # x, y: segments of consecutive constrained increments
        step = math.hypot(o[0], o[1])
        for a in (0, 1):
            if not use[a]:
                self._seg[a] = [0.0, 0.0, 0.0]
                continue
            seg = self._seg[a]
            seg[0] += o[a]
            seg[1] += m[a]
            seg[2] += step
            if abs(seg[0]) >= self.segment[a]:
                self._fit(a, seg[0], seg[1], seg[2])
                self._seg[a] = [0.0, 0.0, 0.0]
        self._heading(o[2], m[2], bool(use[2]))

    def _heading(self, o: float, m: float, use: bool) -> None:
        """Heading evidence per turn (walking straight, the odometry's heading drift per metre is no scale
        error and matching takes it out): turns smaller than ``segment_rad`` are dropped."""
        if not use:
            self._turn, self._back = [0.0, 0.0, 0.0, 0], []
            return
        turning = abs(o) >= self.min_turn_rad
        t = self._turn
        if t[2] == 0.0 and not turning:  # not in a turn: keep the last two increments
            self._back = (self._back + [(o, m)])[-2:]
            return
        if t[2] == 0.0:  # a turn starts: with the two scans before it
            for bo, bm in self._back:
                t[0] += bo
                t[1] += bm
            self._back = []
        t[0] += o
        t[1] += m
        if turning:
            t[2] += abs(o)
            t[3] = 0
        else:
            t[3] += 1
        if t[3] >= 2:  # two scans after the turn: its smear is matched out
            if abs(t[0]) >= self.segment[2]:
                self._fit(2, t[0], t[1], t[2])
            self._turn = [0.0, 0.0, 0.0, 0]

    def _fit(self, axis: int, so: float, sm: float, travel: float) -> None:
        """One segment of evidence (odometry sum so, matched sum sm) into the axis's least squares.

        Old evidence of an axis fades as new evidence of that axis comes in (per metre walked, per
        radian turned): an axis without new evidence (a corridor's axis) keeps its scale however far.
        """
        forget = math.exp(-travel / self.decay_m) if self.decay_m > 0 else 1.0
        self.sxx[axis] = forget * self.sxx[axis] + so * so
        self.sxm[axis] = forget * self.sxm[axis] + so * sm
        self.support[axis] = forget * self.support[axis] + abs(so)
        self.updates += 1
