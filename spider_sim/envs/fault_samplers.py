"""Fault samplers for ``faults=`` (domain randomisation over damage): ``rng -> list of fault entries``.

A sampler is called at each reset with the env's ``np_random`` (seeded by ``reset(seed=)``), so
the same seeds draw the same damage in every env built with the same sampler: a policy and a
baseline evaluated on seeds 100-109 meet the same ten faults.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from spider.robot.description import JOINT_NAMES, LEG_NAMES


def random_leg_fault(rng: np.random.Generator) -> list[dict[str, Any]]:
    """One single-leg fault, uniformly: a leg missing (8 cases) or, as often, one servo limp (24 cases)."""
    leg = LEG_NAMES[int(rng.integers(8))]
    if rng.random() < 0.5:
        return [{"leg": leg, "kind": "missing"}]
    return [{"servo": f"{leg}.{JOINT_NAMES[int(rng.integers(3))]}", "kind": "limp"}]


SAMPLERS: dict[str, Callable[[np.random.Generator], list[dict[str, Any]]]] = {"random-leg": random_leg_fault}
