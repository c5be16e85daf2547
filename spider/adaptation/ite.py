"""Intelligent Trial and Error (Cully et al. 2015): pick the next gait to try on the damaged robot, learn from each trial.

``Adaptation`` holds the candidates (the repertoire's elites, each a gait, a behaviour descriptor and
its performance predicted in the twin, plus any seeded from a diagnosis) and the trials so far.
``propose()`` picks the untried candidate with the highest upper confidence bound mu + kappa sigma
of the GP posterior (spider/adaptation/gp.py); ``tell()`` records what the robot measured. It stops when
the best measured performance reaches ``alpha`` x the best posterior mean of the untried
candidates (nothing left is predicted to do much better), when the trials run out or the next
trial (taken to last as long as the last one) would overrun the robot-time budget, or when
``stop()`` is called: a person's Stop always wins (the station drives this object
the same way the CLI does: propose, run the trial, tell, until ``done``). The chosen gait is the
best measured one.

Defaults: alpha 0.9 and a Matern 5/2 kernel of length 0.4 in descriptor units as in the paper;
the kernel amplitude sigma is 0.1 m/s (the spread of the repertoire's speeds) and ``kappa`` = 1
multiplies the posterior standard deviation in m/s, so an untried behaviour predicted up to about
0.1 m/s slower than an explored one may still be tried first.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spider.adaptation.gp import posterior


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


class Adaptation:
    """The ITE loop as an object: ``while not a.done: c = a.propose(); a.tell(c, run(c))``."""

    def __init__(self, candidates: list[Candidate], alpha: float = 0.9, kappa: float = 1.0, length: float = 0.4,
                 sigma: float = 0.1, noise: float = 0.01, max_trials: int = 15, budget_s: float = 120.0,
                 first: int | None = None) -> None:
        if not candidates:
            raise ValueError("adaptation needs at least one candidate gait (an empty repertoire?)")
        self.candidates = candidates
        self.x = np.array([c.descriptor for c in candidates], dtype=float)
        self.prior = np.array([c.prior for c in candidates], dtype=float)
        self.alpha, self.kappa, self.length, self.sigma, self.noise = alpha, kappa, length, sigma, noise
        self.max_trials, self.budget_s = int(max_trials), float(budget_s)
        self.first = first  # a seeded candidate tried first (a diagnosis' fault-aware gait)
        self.trials: list[Trial] = []
        self.reason: str | None = None  # why it stopped, once done

    # ---- the posterior ----------------------------------------------------------------------
    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and sd (n,) [m/s] of every candidate."""
        idx = np.array([t.index for t in self.trials], dtype=int)
        y = np.array([t.performance for t in self.trials], dtype=float)
        return posterior(self.x, self.prior, self.x[idx], y, self.prior[idx], self.length, self.sigma, self.noise)

    @property
    def robot_s(self) -> float:
        return float(sum(t.robot_s for t in self.trials))

    @property
    def best(self) -> Trial | None:
        """The best trial measured so far (the gait adaptation chooses)."""
        return max(self.trials, key=lambda t: t.performance) if self.trials else None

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
            self.reason = "every candidate tried"
        elif self.trials:
            mu, _ = self.predict()
            untried = np.ones(len(mu), dtype=bool)
            untried[[t.index for t in self.trials]] = False
            best = self.best.performance
            if best >= self.alpha * float(mu[untried].max()):
                self.reason = f"measured {best:.3f} m/s >= {self.alpha:g} x best prediction {float(mu[untried].max()):.3f} m/s"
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
        mu, sd = self.predict()
        ucb = mu + self.kappa * sd
        ucb[list(tried)] = -np.inf
        return int(np.argmax(ucb))

    def tell(self, index: int, performance: float, speed_mps: float, turn_rad: float, robot_s: float,
             detail: dict[str, Any] | None = None) -> Trial:
        """Record one trial of candidate ``index`` (what the robot measured: never ground truth)."""
        perf = float(performance) if np.isfinite(performance) else -1.0  # a fall or a lost estimate: as bad as it gets
        trial = Trial(int(index), perf, float(speed_mps), float(turn_rad), float(robot_s), dict(detail or {}))
        self.trials.append(trial)
        return trial
