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
