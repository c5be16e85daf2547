"""Intelligent Trial and Error (Cully et al. 2015): pick the next gait to try on the damaged robot, learn from each trial.

``Adaptation`` holds the candidates (the repertoire's elites, each a gait, a behaviour descriptor and
its performance predicted in the twin, plus any seeded from a diagnosis) and the trials so far.
``propose()`` picks the untried candidate with the highest upper confidence bound mu + kappa sigma
of the GP posterior (spider/adaptation/gp.py); ``tell()`` records what the robot measured. It stops when
the best measured trial is straight (SLAM-measured heading drift within ``max_drift_deg_per_m``) and
its performance reaches ``alpha`` x the best posterior mean of the untried candidates (nothing left is
predicted to do much better), when the trials run out or the next trial (taken to last as long as
the last one) would overrun the robot-time budget, or when ``stop()`` is called: a person's Stop
always wins (the station drives this object the same way the CLI does: propose, run the trial,
tell, until ``done``). The chosen gait is the best measured one, with its heading trim.

Heading drift counts twice. A trial's score (what the GP learns and the choice ranks) is the
repertoire's performance (speed minus 2 m/s per rad/s of turn) less ``drift_cost`` m/s per deg/m of
drift beyond the tolerance (up to 10 deg/m of it). And a trial whose speed is enough to stop on (or the diagnosis's
seed, whatever its speed) but drifts is followed by a *trim trial* of the same candidate: the gait with a ``heading_trim`` (gait/params.py, a left/right
stance stroke overlay that leaves the candidate's own parameters and descriptor alone) set from
the drift SLAM measured: t' = t - drift / gain, the gain first ``TRIM_GAIN_DEG_PER_M`` and then the
secant of the candidate's own trims. At most ``max_trims`` trims per candidate, and none for a gait
turning more than 20 deg/m (that is a spin a stroke trim cannot undo).

Defaults: alpha 0.9 and a Matern 5/2 kernel of length 0.4 in descriptor units as in the paper;
the kernel amplitude sigma is 0.1 m/s (the spread of the repertoire's speeds) and ``kappa`` = 1
multiplies the posterior standard deviation in m/s, so an untried behaviour predicted up to about
0.1 m/s slower than an explored one may still be tried first. The drift tolerance, 1 deg/m, is
half the goal of 2 deg/m: a 3 s trial window measures the heading to a few tenths of a degree.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spider.adaptation.gp import posterior

TRIM_GAIN_DEG_PER_M = 170.0  # drift per unit heading_trim, measured on the intact tetrapod at 0.2 m/s in the twin
MAX_TRIM = 0.3  # as gait.params.MAX_HEADING_TRIM
TRIMMABLE_DRIFT_DEG_PER_M = 20.0  # a gait that turns faster than this is spinning, not drifting: it is not trimmed
DRIFT_EXCESS_CAP_DEG_PER_M = 10.0  # the score's drift term stops growing here (the turn term already sinks a spin)


@dataclass
class Candidate:
    """One gait the adaptation may try."""

    gait: dict[str, Any]  # a gait: mapping (what the description's gait section takes)
    descriptor: np.ndarray  # (8,) behaviour descriptor (leg-contact fractions)
    prior: float  # predicted performance [m/s] (the repertoire's, measured in the twin)
    label: str = ""  # where it came from ("cell 12345", "diagnosis: walk without L3")


@dataclass
class Trial:
    """What one trial on the robot measured (by the robot's own estimate)."""

    index: int  # candidate
    performance: float  # [m/s]
    speed_mps: float
    turn_rad: float
    robot_s: float  # robot time the trial took [s]
    detail: dict[str, Any] = field(default_factory=dict)
    drift_deg_per_m: float = float("nan")  # heading change per metre walked (NaN: not measured)
    heading_trim: float = 0.0  # the trim the trial walked with
    gait: dict[str, Any] = field(default_factory=dict)  # the gait the trial walked (the candidate's, with its trim)


class Adaptation:
    """The ITE loop as an object: ``while not a.done: c = a.propose(); a.tell(c, run(c))``."""

    def __init__(self, candidates: list[Candidate], alpha: float = 0.9, kappa: float = 1.0, length: float = 0.4,
                 sigma: float = 0.1, noise: float = 0.01, max_trials: int = 15, budget_s: float = 120.0,
                 first: int | None = None, max_drift_deg_per_m: float = 1.0, drift_cost: float = 0.02,
                 max_trims: int = 3) -> None:
        if not candidates:
            raise ValueError("adaptation needs at least one candidate gait (an empty repertoire?)")
        self.candidates = candidates
        self.x = np.array([c.descriptor for c in candidates], dtype=float)
        self.prior = np.array([c.prior for c in candidates], dtype=float)
        self.alpha, self.kappa, self.length, self.sigma, self.noise = alpha, kappa, length, sigma, noise
        self.max_trials, self.budget_s = int(max_trials), float(budget_s)
        self.first = first  # a seeded candidate tried first (a diagnosis' fault-aware gait)
        self.max_drift, self.drift_cost, self.max_trims = float(max_drift_deg_per_m), float(drift_cost), int(max_trims)
        self.trims = np.zeros(len(candidates))  # the heading trim each candidate walks with next
        self.trials: list[Trial] = []
        self.reason: str | None = None  # why it stopped, once done
        self._retrim: int | None = None  # a candidate whose last trial drifted: tried again, trimmed, next

    # ---- the posterior ----------------------------------------------------------------------
    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and sd (n,) [m/s] of every candidate."""
        best: dict[int, float] = {}  # a trimmed candidate is known by its best trim
        for t in self.trials:
            best[t.index] = max(best.get(t.index, -np.inf), t.performance)
        idx = np.array(sorted(best), dtype=int)
        y = np.array([best[i] for i in idx.tolist()], dtype=float)
        return posterior(self.x, self.prior, self.x[idx], y, self.prior[idx], self.length, self.sigma, self.noise)

    def straight(self, trial: Trial) -> bool:
        """Whether a trial's measured drift is within the tolerance (an unmeasured drift counts as straight)."""
        return not abs(trial.drift_deg_per_m) > self.max_drift

    @property
    def robot_s(self) -> float:
        return float(sum(t.robot_s for t in self.trials))

    @property
    def best(self) -> Trial | None:
        """The best trial measured so far (the gait adaptation chooses): its score, a straight one on a tie."""
        return max(self.trials, key=lambda t: (t.performance, self.straight(t))) if self.trials else None

    @property
    def best_gait(self) -> dict[str, Any] | None:
        """The gait of the best trial, as it walked (with its heading trim)."""
        return None if self.best is None else dict(self.best.gait)

    def gait_of(self, index: int) -> dict[str, Any]:
        """The gait a trial of candidate ``index`` walks: the candidate's, with its current heading trim overlaid."""
        gait = dict(self.candidates[index].gait)
        trim = float(self.trims[index])
        if trim:
            gait["heading_trim"] = trim
        return gait

    @property
    def done(self) -> bool:
        return self.reason is not None or self._check() is not None

    def _check(self) -> str | None:
        if self.reason is not None:
            return self.reason
        if len(self.trials) >= self.max_trials:
            self.reason = f"{len(self.trials)} trials (the most allowed)"
        elif self.trials and self.robot_s + self.trials[-1].robot_s > self.budget_s + 1e-9:  # the next would overrun it
            self.reason = (f"robot-time budget spent ({self.robot_s:.0f} of {self.budget_s:.0f} s, "
                           f"a trial takes {self.trials[-1].robot_s:.0f} s)")
        elif len({t.index for t in self.trials}) >= len(self.candidates):
            if self._retrim is None or self.straight(self.best):  # a pending trim is still worth its trial
                self.reason = "every candidate tried"
        elif self.trials:
            mu, _ = self.predict()
            untried = np.ones(len(mu), dtype=bool)
            untried[[t.index for t in self.trials]] = False
            best = self.best.performance
            if best >= self.alpha * float(mu[untried].max()) and self.straight(self.best):
                self.reason = (f"measured {best:.3f} m/s at {self.best.drift_deg_per_m:+.2f} deg/m >= {self.alpha:g} x best "
                               f"prediction {float(mu[untried].max()):.3f} m/s")
        return self.reason

    def stop(self, why: str = "stopped by a person") -> None:
        """End now (a person's Stop): ``done`` becomes True and ``propose`` returns None."""
        self.reason = why

    # ---- the loop ---------------------------------------------------------------------------
    def propose(self) -> int | None:
        """The candidate to try next (index), None when done."""
        if self.done:
            return None
        tried = {t.index for t in self.trials}
        if not self.trials and self.first is not None:
            return self.first
        if self._retrim is not None:
            return self._retrim
        mu, sd = self.predict()
        ucb = mu + self.kappa * sd
        ucb[list(tried)] = -np.inf
        return int(np.argmax(ucb))

    def tell(self, index: int, performance: float, speed_mps: float, turn_rad: float, robot_s: float,
             detail: dict[str, Any] | None = None, drift_deg_per_m: float = float("nan")) -> Trial:
        """Record one trial of candidate ``index`` (what the robot measured: never ground truth).

        ``performance`` is the repertoire's measure; the trial's score takes off the drift beyond the
        tolerance. A fast but drifting trial sets the candidate's next trim and makes it the next proposal.
        """
        index = int(index)
        perf = float(performance) if np.isfinite(performance) else -1.0  # a fall or a lost estimate: as bad as it gets
        drift = float(drift_deg_per_m)
        excess = min(max(abs(drift) - self.max_drift, 0.0), DRIFT_EXCESS_CAP_DEG_PER_M) if np.isfinite(drift) else 0.0
        trial = Trial(index, perf - self.drift_cost * excess, float(speed_mps), float(turn_rad), float(robot_s), dict(detail or {}),
                      drift, float(self.trims[index]), self.gait_of(index))
        self.trials.append(trial)
        self._retrim = None
        if excess > 0.0 and abs(drift) <= TRIMMABLE_DRIFT_DEG_PER_M:
            mine = [t for t in self.trials if t.index == index]
            mu, _ = self.predict()
            untried = np.ones(len(mu), dtype=bool)
            untried[[t.index for t in self.trials]] = False
            bar = self.alpha * float(mu[untried].max()) if untried.any() else -np.inf
            trim = self._next_trim(mine)
            # the speed is what a trim keeps; the diagnosis's seed (``first``) is trimmed whatever its speed: it is the gait
            # made for this damage, and a prior built on the intact robot can set the bar beyond what the damage allows
            fast = float(speed_mps) >= bar or index == self.first
            if len(mine) <= self.max_trims and fast and trim != trial.heading_trim:
                self.trims[index] = trim
                self._retrim = index
        return trial

    def _next_trim(self, mine: list[Trial]) -> float:
        """The trim that should cancel the last trial's drift: secant over this candidate's two latest trims, else the nominal gain."""
        last = mine[-1]
        gain = TRIM_GAIN_DEG_PER_M
        if len(mine) >= 2 and abs(last.heading_trim - mine[-2].heading_trim) > 1e-6:
            secant = (last.drift_deg_per_m - mine[-2].drift_deg_per_m) / (last.heading_trim - mine[-2].heading_trim)
            if 0.3 * TRIM_GAIN_DEG_PER_M <= secant <= 3.0 * TRIM_GAIN_DEG_PER_M:
                gain = secant
        return round(float(np.clip(last.heading_trim - last.drift_deg_per_m / gain, -MAX_TRIM, MAX_TRIM)), 4)
