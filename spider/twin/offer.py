"""What a diagnosis offers to do: a fault on one leg offers "walk without L3" (the gait's LegLost).

A diagnosis names hypotheses ("L3.femur limp", "L3.tibia stuck", "L3 missing", "left feet slip",
"obstacle front", "nominal"). The servo faults and a missing leg are faults OF a leg: folding that
leg clear and walking on the other seven (gait/lost_legs.py) is the remedy the gait has, so the
diagnosis offers it. The leg's belief is the sum over every hypothesis naming it (a limp femur and
a missing tibia of L3 both say "L3 does not carry"); the offer is made when the best hypothesis is
on a leg and that leg's belief is at least ``MIN_P``. A slip, an obstacle or 'nominal' offers
nothing: folding a leg does not help there (a collision is for the navigator, as in Nav2's
recovery behaviours, not for the gait).

An offer is advice, as a ROS action server's result is: ``spider run --adapt`` takes it on its own
(the loop issues ``LegLost(leg)``), otherwise a person decides.
"""

from __future__ import annotations

from typing import Iterable, Sequence

from spider.runtime.vocabulary import LEG_NAMES

MIN_P = 0.5  # the leg's summed probability for an offer: more likely the leg than anything else together
LEG_FAULT_KINDS = ("limp", "stuck", "missing")


def fault_leg(label: str) -> str | None:
    """The leg a hypothesis label puts a fault on ("L3.femur limp" -> "L3", "R2 missing" -> "R2"), else None."""
    what, _, kind = str(label).rpartition(" ")
    leg = what.split(".")[0]
    return leg if kind in LEG_FAULT_KINDS and leg in LEG_NAMES else None


def offer(ranked: Sequence[tuple[str, float]] | Iterable[dict]) -> dict | None:
    """``{"action": "walk without L3", "command": "leg_lost L3", "leg": "L3", "p": 0.95}`` or None.

    ``ranked``: best first, as ``(label, p)`` pairs or ``{"fault", "p"}`` dicts (the diagnosis entry's form).
    ``command`` is the command-file word for the same action (spider/runtime/command_file.py).
    """
    pairs = [(r["fault"], float(r["p"])) if isinstance(r, dict) else (str(r[0]), float(r[1])) for r in ranked]
    if not pairs:
        return None
    leg = fault_leg(pairs[0][0])
    if leg is None:
        return None
    p = sum(q for label, q in pairs if fault_leg(label) == leg)
    if p < MIN_P:
        return None
    return {"action": f"walk without {leg}", "command": f"leg_lost {leg}", "leg": leg, "p": round(min(p, 1.0), 4)}
