"""Faults of a twin's robot: the ``faults:`` section of the robot description, typed and validated.

A fault names one servo (``servo: L2.femur``) or one leg (``leg: R3``) and a kind; units are in the
parameter's name, as everywhere in the description:

    limp      servo  no holding torque (stripped gears, dead channel); the gearbox damping stays
    stuck     servo  at_deg: holds this joint angle whatever it is told (a burnt servo)
    weak      servo  torque_fraction in (0, 1]: stall torque scaled
    slow      servo  speed_fraction in (0, 1]: no-load speed scaled
    offset    servo  offset_deg in [-45, 45]: the joint sits this far from what it is told
                     (horn one spline off: 14.4 deg per tooth on a 25T spline)
    missing   leg    tibia and foot gone (snapped below the tibia servo); coxa and femur stay
    friction  leg    sliding in (0, 2]: that foot's sliding friction coefficient (a worn foot)

One fault per servo and one per leg (two would contradict each other); a missing leg's tibia
servo still exists (it sits on the femur), so it may carry a servo fault too. Faults describe a
twin's robot: the sim honours them, the real backend refuses a description that has any.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

from spider.errors import ConfigError
from spider.robot.description import JOINT_NAMES, LEG_NAMES
# kind -> (what it names: "servo" or "leg", its parameter key or None)
FAULT_KINDS: dict[str, tuple[str, str | None]] = {
    "limp": ("servo", None),
    "stuck": ("servo", "at_deg"),
    "weak": ("servo", "torque_fraction"),
    "slow": ("servo", "speed_fraction"),
    "offset": ("servo", "offset_deg"),
    "missing": ("leg", None),
    "friction": ("leg", "sliding"),
}
# parameter key -> (lowest, highest, lowest excluded); at_deg is checked against the joint's limits
VALUE_RANGES: dict[str, tuple[float, float, bool]] = {
    "torque_fraction": (0.0, 1.0, True),
    "speed_fraction": (0.0, 1.0, True),
    "offset_deg": (-45.0, 45.0, False),
    "sliding": (0.0, 2.0, True),
}


@dataclass(frozen=True)
class Fault:
    """One fault: ``kind`` on ``leg`` (and ``joint`` for servo faults), ``value`` in its key's unit."""

    kind: str
    leg: str
    joint: str | None = None  # None for the leg faults (missing, friction)
    value: float | None = None  # at_deg, torque_fraction, speed_fraction, offset_deg or sliding

    @property
    def leg_index(self) -> int:
        return LEG_NAMES.index(self.leg)

    @property
    def joint_index(self) -> int | None:
        return None if self.joint is None else JOINT_NAMES.index(self.joint)

    @property
    def target(self) -> str:
        """``L2.femur`` for a servo fault, ``R3`` for a leg fault."""
        return self.leg if self.joint is None else f"{self.leg}.{self.joint}"

    @property
    def key(self) -> str | None:
        """The parameter's key in the description (``at_deg``, ...), None for limp and missing."""
        return FAULT_KINDS[self.kind][1]

    def to_dict(self) -> dict[str, Any]:
        """The description's form: ``{servo: L2.tibia, kind: stuck, at_deg: -60}``."""
        out: dict[str, Any] = {"servo": self.target} if self.joint is not None else {"leg": self.leg}
        out["kind"] = self.kind
        if self.key is not None:
            out[self.key] = self.value
        return out

    def __str__(self) -> str:
        """``L3.femur limp``, ``L2.tibia stuck at_deg=-60``: the names a diagnosis uses."""
        return f"{self.target} {self.kind}" + ("" if self.key is None else f" {self.key}={self.value:g}")


def _show(entry: Any) -> str:
    if isinstance(entry, dict):
        return "{" + ", ".join(f"{k}: {v}" for k, v in entry.items()) + "}"
    return repr(entry)


def parse_fault(entry: Any, joint_limits_deg: Sequence[tuple[float, float]] | None = None) -> Fault:
    """One entry (a mapping as in the YAML, or a Fault) -> Fault; ValueError says what is wrong.

    ``joint_limits_deg``: (lower, upper) per joint kind, coxa/femur/tibia, for ``stuck``'s at_deg.
    """
    if isinstance(entry, Fault):
        entry = entry.to_dict()
    if not isinstance(entry, dict):
        raise ValueError("a fault is a mapping like {servo: L2.femur, kind: limp}")
    kind = entry.get("kind")
    if kind is None:
        raise ValueError("missing 'kind'")
    if kind not in FAULT_KINDS:
        raise ValueError(f"unknown kind '{kind}'; choose one of: {', '.join(FAULT_KINDS)}")
    names, key = FAULT_KINDS[kind]
    allowed = {"kind", names} | ({key} if key else set())
    unknown = [str(k) for k in entry if k not in allowed]
    if unknown:
        raise ValueError(f"unknown key '{unknown[0]}' for kind {kind}; it takes: {', '.join(sorted(allowed))}")
    if names not in entry:
        raise ValueError(f"kind {kind} names a {names} ('{names}: {'L2.femur' if names == 'servo' else 'R3'}')")
    where = str(entry[names])
    if names == "servo":
        leg, _, joint = where.partition(".")
        if leg not in LEG_NAMES:
            raise ValueError(f"unknown leg '{leg}' in servo '{where}'; legs are {', '.join(LEG_NAMES)}")
        if joint not in JOINT_NAMES:
            raise ValueError(f"unknown joint '{joint}' in servo '{where}'; joints are {', '.join(JOINT_NAMES)}")
    else:
        leg, joint = where, None
        if leg not in LEG_NAMES:
            raise ValueError(f"unknown leg '{leg}'; legs are {', '.join(LEG_NAMES)}")
    value = None
    if key is not None:
        if key not in entry:
            raise ValueError(f"kind {kind} needs '{key}'")
        raw = entry[key]
        if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
            raise ValueError(f"{key} must be a finite number, got {raw!r}")
        value = float(raw)
        if key == "at_deg":
            lo, hi = joint_limits_deg[JOINT_NAMES.index(joint)] if joint_limits_deg is not None else (-180.0, 180.0)
            if not lo <= value <= hi:
                raise ValueError(f"at_deg {value:g} is outside the {joint}'s limits [{lo:g}, {hi:g}] deg")
        else:
            lo, hi, open_low = VALUE_RANGES[key]
            if (value <= lo if open_low else value < lo) or value > hi:
                raise ValueError(f"{key} {value:g} is out of range {'(' if open_low else '['}{lo:g}, {hi:g}]")
    return Fault(kind=kind, leg=leg, joint=joint, value=value)


def parse_faults(entries: Iterable[Any] | None, joint_limits_deg: Sequence[tuple[float, float]] | None = None,
                 source: str | None = None, existing: Sequence[Fault] = ()) -> tuple[Fault, ...]:
    """A list of entries (mappings or Faults; None: no faults) -> validated Faults.

    ``existing``: faults already acting (the description's), which the entries may not double.
    Raises one ConfigError naming ``source`` (the description file, when there is one) and the entry.
    """
    prefix = f"robot description {source}: " if source else ""
    if entries is None:
        return ()
    if isinstance(entries, (dict, str, Fault)) or not isinstance(entries, Iterable):
        raise ConfigError(f"{prefix}faults must be a list of entries like {{servo: L2.femur, kind: limp}}, got {entries!r}")
    out: list[Fault] = []
    taken: dict[str, str] = {f.target: "already acting" for f in existing}
    for i, entry in enumerate(entries):
        shown = _show(entry.to_dict() if isinstance(entry, Fault) else entry)  # as the user wrote it
        try:
            fault = parse_fault(entry, joint_limits_deg)
        except ValueError as exc:
            raise ConfigError(f"{prefix}faults[{i}] {shown}: {exc}") from None
        if fault.target in taken:
            raise ConfigError(f"{prefix}faults[{i}] {shown}: {fault.target} already has a fault "
                              f"({taken[fault.target]}); one fault per servo and per leg")
        taken[fault.target] = f"faults[{i}]"
        out.append(fault)
    return tuple(out)
