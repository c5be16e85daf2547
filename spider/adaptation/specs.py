"""What a person types for damage: a fault list (``--faults``) and a diagnosis label (``--seed-diagnosis``).

``--faults SPEC``: a YAML or JSON file, or the same text inline, holding a list of fault entries as
in the description's ``faults:`` section (or a mapping with a ``faults:`` key), e.g.
``'[{leg: L3, kind: missing}]'``. A diagnosis label is the shadow twin's name of a fault
(spider.robot.faults.Fault.__str__): ``L3 missing``, ``L3.femur limp``; a leg named by a
missing, limp or stuck fault is taken as lost (the fault-aware gait walks without it).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

import yaml

from spider.errors import ConfigError
from spider.robot.description import LEG_NAMES

LOST_KINDS = ("missing", "limp", "stuck")  # a leg with one of these cannot be trusted to carry: the gait folds it


def faults_from_spec(spec: str | None, desc: Any) -> tuple:
    """``--faults`` text or file -> validated Faults (spider.robot.faults); ConfigError naming the spec."""
    from spider.robot.faults import parse_faults

    if spec is None:
        return ()
    path = Path(spec)
    source = str(path) if path.is_file() else "--faults"
    try:
        raw = yaml.safe_load(path.read_text() if path.is_file() else spec)
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"--faults {spec}: not a YAML/JSON fault list ({' '.join(str(exc).split())})") from None
    if isinstance(raw, dict) and "faults" in raw:
        raw = raw["faults"]
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list):
        raise ConfigError(f"--faults {spec}: expected a list of entries like {{leg: L3, kind: missing}} (a file or inline)")
    return parse_faults(raw, desc.joint_limits_deg(), source=source)


LIFTING_JOINT = "femur"  # the joint that lifts a leg: limp or stuck, the leg cannot be folded clear and drags


def dragging_of(labels: Iterable[str]) -> dict[str, str]:
    """Diagnosis labels -> {leg: why} for the lost legs that cannot be lifted (``"L2.femur limp"`` -> ``{"L2": "femur limp"}``).

    A folded posture needs the femur to hold the leg up against gravity; with the femur limp (no
    torque) or stuck the foot stays on the floor whatever the gait tells it, so the gait must plan
    around its drag instead of assuming the leg is clear. Labels are checked by ``lost_legs_of``.
    """
    out: dict[str, str] = {}
    for label in labels:
        words = str(label).replace(",", " ").split()
        if len(words) >= 2 and "." in words[0] and words[1] in ("limp", "stuck"):
            leg, joint = words[0].upper().split(".", 1)
            if joint.lower() == LIFTING_JOINT and leg in LEG_NAMES:
                out.setdefault(leg, f"{LIFTING_JOINT} {words[1]}")
    return out


def drag_notes(dragging: dict[str, str]) -> list[str]:
    """One line per dragging leg, as the adaptation reports it: ``L2 drags: femur limp, cannot be lifted``."""
    return [f"{leg} drags: {why}, cannot be lifted" for leg, why in dragging.items()]


def lost_legs_of(labels: Iterable[str]) -> tuple[str, ...]:
    """Diagnosis labels (``"L3 missing"``, ``"R2.femur limp"``) -> the legs to walk without; ConfigError on a bad label."""
    legs: list[str] = []
    for label in labels:
        words = str(label).replace(",", " ").split()
        if len(words) < 2:
            raise ConfigError(f"--seed-diagnosis {label!r}: expected 'LEG KIND' or 'LEG.JOINT KIND', e.g. 'L3 missing'")
        leg = words[0].split(".")[0].upper()
        if leg not in LEG_NAMES:
            raise ConfigError(f"--seed-diagnosis {label!r}: unknown leg '{leg}'; legs are {' '.join(LEG_NAMES)}")
        if words[1] in LOST_KINDS and leg not in legs:
            legs.append(leg)
    return tuple(legs)
