"""The gaits an adaptation chooses from: the repertoire's elites, and the fault-aware gait a diagnosis points to."""

from __future__ import annotations

from typing import Any, Iterable

import numpy as np

from spider.adaptation.ite import Candidate
from spider.adaptation.map_elites import Archive


def from_archive(archive: Archive, min_performance: float = 0.0) -> list[Candidate]:
    """Every elite that walked forward in the twin (performance > ``min_performance``) as a candidate."""
    from gait.repertoire_params import decode

    a = archive.arrays()
    keep = np.flatnonzero(a["performance"] > min_performance)
    return [Candidate(decode(a["genomes"][k]), a["descriptors"][k], float(a["performance"][k]), f"cell {int(a['cells'][k])}")
            for k in keep]


def fault_aware(desc: Any, lost_legs: Iterable[str], prior: float, dragging: Iterable[str] = ()) -> Candidate:
    """The fault-aware gait without ``lost_legs`` (gait/lost_legs.py); its descriptor is its planned leg contact
    (the re-phased duty on the working legs, 0 on the folded ones), its prior the given one. ``dragging``: the lost
    legs that cannot be lifted (specs.dragging_of), trailed instead of folded and still never counted as support."""
    from dataclasses import replace

    from gait.engine import GaitEngine
    from gait.commands import LEG_NAMES

    legs = tuple(lost_legs)
    drag = [leg for leg in legs if leg in set(dragging)]
    engine = GaitEngine(desc.geometry(), replace(desc.gait_params(), lost_legs=tuple(LEG_NAMES.index(leg) for leg in legs)))
    descriptor = np.where(engine.lost, 0.0, engine.duty)
    gait: dict[str, Any] = {"lost_legs": list(legs)}
    if drag:
        gait["dragging_legs"] = drag
    label = f"diagnosis: walk without {' '.join(legs)}" + (f" ({' '.join(drag)} dragging)" if drag else "")
    return Candidate(gait, descriptor, float(prior), label)
