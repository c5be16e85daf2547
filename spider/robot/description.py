"""The robot description: one typed, validated view of models/spider.yaml for every layer.

Geometry feeds the kinematics (``geometry()`` -> ``gait.LegGeometry``) and the MJCF generator;
the servo map and servo model feed the servo layer (spider/robot/servo.py) and both backends.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable

import numpy as np
import yaml

from gait.kinematics import LegGeometry, leg_ik, neutral_feet
from gait.params import GaitParams, gait_params_from
from spider.errors import ConfigError
from spider.paths import DEFAULT_DESCRIPTION

if TYPE_CHECKING:
    from spider.robot.faults import Fault

LEG_NAMES = ("L1", "L2", "L3", "L4", "R1", "R2", "R3", "R4")
JOINT_NAMES = ("coxa", "femur", "tibia")


@dataclass(frozen=True)
class ServoModel:
    """A hobby servo class, from its datasheet (see models/spider.yaml for the figures used)."""

    name: str
    stall_torque_nm: float
    no_load_speed_rad_s: float
    position_gain_nm_per_rad: float
    dampratio: float
    pwm_frequency_hz: float


@dataclass(frozen=True)
class ServoBoard:
    """One PCA9685 board: I2C address and its (calibratable) oscillator frequency."""

    address: int
    reference_clock_hz: float


@dataclass(frozen=True)
class LidarSpec:
    """Mount and sensor parameters of the 2D lidar (RPLidar A1 class by default)."""

    model: str
    mount_m: np.ndarray  # (3,) scan origin in the body frame [m]
    mass_kg: float
    rate_hz: float
    samples_per_rev: int
    range_min_m: float
    range_max_m: float
    range_noise_m: float
    dropout_prob: float
    grazing_dropout_deg: float


@dataclass(frozen=True)
class RobotDescription:
    """Everything the code needs to know about the robot; arrays are indexed [leg, joint]."""

    name: str
    body_size_m: np.ndarray  # (3,) box length, width, height [m]
    body_mass_kg: float
    leg_names: tuple[str, ...]
    mount_m: np.ndarray  # (8, 3) [m]
    yaw_rad: np.ndarray  # (8,) [rad]
    coxa_m: float
    femur_m: float
    tibia_m: float
    coxa_mass_kg: float
    femur_mass_kg: float
    tibia_mass_kg: float
    hip_servo_mass_kg: float
    foot_radius_m: float
    foot_friction: tuple[float, float, float]
    joint_lower_rad: np.ndarray  # (8, 3)
    joint_upper_rad: np.ndarray  # (8, 3)
    joint_damping: float
    joint_armature: float
    joint_frictionloss: float
    stance_foot_radius_m: float
    stance_body_height_m: float
    lidar: LidarSpec
    servo: ServoModel
    boards: tuple[ServoBoard, ...]
    board_index: np.ndarray  # (8, 3) int, index into ``boards``
    channel: np.ndarray  # (8, 3) int, PCA9685 channel 0..15
    direction: np.ndarray  # (8, 3) +1 / -1
    pulse_min_us: np.ndarray  # (8, 3)
    pulse_max_us: np.ndarray  # (8, 3)
    actuation_range_deg: np.ndarray  # (8, 3)
    joint_at_mid_rad: np.ndarray  # (8, 3) joint angle at servo mid range
    trim_deg: np.ndarray  # (8, 3) calibration, servo degrees
    gait_defaults: dict[str, Any] = field(default_factory=dict)
    source: Path | None = None
    faults: tuple["Fault", ...] = ()  # a twin's damage (spider/robot/faults.py); empty for a real robot

    def joint_limits_deg(self) -> tuple[tuple[float, float], ...]:
        """(lower, upper) [deg] per joint kind, coxa/femur/tibia (the same on every leg)."""
        lo, hi = np.rad2deg(self.joint_lower_rad[0]), np.rad2deg(self.joint_upper_rad[0])
        return tuple((float(a), float(b)) for a, b in zip(lo, hi))

    def with_faults(self, entries: Iterable[Any] | None) -> "RobotDescription":
        """A copy whose faults are ``entries`` (mappings as in the YAML, or Faults; None or []: none), validated."""
        from spider.robot.faults import parse_faults

        return replace(self, faults=parse_faults(entries, self.joint_limits_deg()))

    def geometry(self) -> LegGeometry:
        """The kinematic model as plain arrays for the gait layer."""
        return LegGeometry(
            mount=self.mount_m.copy(),
            yaw=self.yaw_rad.copy(),
            coxa=self.coxa_m,
            femur=self.femur_m,
            tibia=self.tibia_m,
            lower=self.joint_lower_rad[0].copy(),
            upper=self.joint_upper_rad[0].copy(),
        )

    def gait_params(self) -> GaitParams:
        """The gait engine's parameters: the ``gait:`` section on top of the stance values (validated at load)."""
        return gait_params_from(self.gait_defaults, self.stance_foot_radius_m, self.stance_body_height_m, self.foot_radius_m)

    @property
    def total_mass_kg(self) -> float:
        """Body + lidar + eight legs with their servos [kg]."""
        per_leg = self.hip_servo_mass_kg + self.coxa_mass_kg + self.femur_mass_kg + self.tibia_mass_kg
        return self.body_mass_kg + self.lidar.mass_kg + 8 * per_leg

    def with_trims(self, trim_deg: np.ndarray) -> "RobotDescription":
        """A copy with new calibration trims (8, 3) [servo deg]."""
        trim = np.asarray(trim_deg, dtype=float)
        if trim.shape != (8, 3) or not np.all(np.isfinite(trim)):
            raise ConfigError(f"trims must be a finite (8, 3) array, got shape {trim.shape}")
        return replace(self, trim_deg=trim)


def _get(d: dict, key: str, where: str) -> Any:
    if not isinstance(d, dict) or key not in d:
        raise ConfigError(f"robot description: missing '{key}' in {where}")
    return d[key]


def _array(value: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"robot description: {what} is not numeric: {value!r}") from exc
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise ConfigError(f"robot description: {what} must be finite with shape {shape}, got {arr.shape}")
    return arr


def parse_description(raw: dict, source: Path | None = None) -> RobotDescription:
    """Validate a description mapping (the YAML's content) into a RobotDescription."""
    legs = _get(raw, "legs", "top level")
    if not isinstance(legs, list) or [leg.get("name") for leg in legs] != list(LEG_NAMES):
        raise ConfigError(f"robot description: 'legs' must list {', '.join(LEG_NAMES)} in that order")
    seg = _get(raw, "segments", "top level")
    joints = _get(raw, "joints", "top level")
    limits = _get(joints, "limits_deg", "joints")
    lower = np.deg2rad([float(_get(limits, j, "joints.limits_deg")[0]) for j in JOINT_NAMES])
    upper = np.deg2rad([float(_get(limits, j, "joints.limits_deg")[1]) for j in JOINT_NAMES])
    if np.any(lower >= upper):
        raise ConfigError("robot description: every joint limit must have lower < upper")
    lid = _get(raw, "lidar", "top level")
    sm = _get(raw, "servo_model", "top level")
    defaults = _get(raw, "servo_defaults", "top level")
    smap = _get(raw, "servo_map", "top level")
    if [row.get("leg") for row in smap] != list(LEG_NAMES):
        raise ConfigError(f"robot description: 'servo_map' must list {', '.join(LEG_NAMES)} in that order")
    boards = tuple(
        ServoBoard(int(b["address"]), float(b.get("reference_clock_hz", 25e6))) for b in _get(raw, "servo_boards", "top level")
    )
    board_index = np.array([[row["board"]] * 3 for row in smap], dtype=int)
    channel = _array([row["channels"] for row in smap], (8, 3), "servo_map channels").astype(int)
    direction = _array([row["direction"] for row in smap], (8, 3), "servo_map direction")
    if np.any((board_index < 0) | (board_index >= len(boards))):
        raise ConfigError(f"robot description: servo_map board must be 0..{len(boards) - 1}")
    if np.any((channel < 0) | (channel > 15)) or not np.all(np.isin(direction, (-1, 1))):
        raise ConfigError("robot description: channels must be 0..15 and directions +1 or -1")
    pairs = set(zip(board_index.ravel().tolist(), channel.ravel().tolist()))
    if len(pairs) != 24:
        raise ConfigError("robot description: two joints share one board channel in servo_map")
    ones = np.ones((8, 3))
    mid = _get(defaults, "joint_at_mid_deg", "servo_defaults")
    trim = _array(_get(_get(raw, "calibration", "top level"), "trim_deg", "calibration"), (8, 3), "calibration.trim_deg")
    faults_raw = raw.get("faults")
    gait = raw.get("gait") or {}
    if not isinstance(gait, dict):
        raise ConfigError(f"robot description: 'gait' must be a mapping of gait settings, got {gait!r}")
    desc = RobotDescription(
        name=str(raw.get("name", "spider")),
        body_size_m=_array(_get(raw["body"], "size_m", "body"), (3,), "body.size_m"),
        body_mass_kg=float(_get(raw["body"], "mass_kg", "body")),
        leg_names=LEG_NAMES,
        mount_m=_array([leg["mount_m"] for leg in legs], (8, 3), "legs mount_m"),
        yaw_rad=np.deg2rad(_array([leg["yaw_deg"] for leg in legs], (8,), "legs yaw_deg")),
        coxa_m=float(seg["coxa_m"]),
        femur_m=float(seg["femur_m"]),
        tibia_m=float(seg["tibia_m"]),
        coxa_mass_kg=float(seg["coxa_mass_kg"]),
        femur_mass_kg=float(seg["femur_mass_kg"]),
        tibia_mass_kg=float(seg["tibia_mass_kg"]),
        hip_servo_mass_kg=float(seg["hip_servo_mass_kg"]),
        foot_radius_m=float(seg["foot_radius_m"]),
        foot_friction=tuple(float(x) for x in seg["foot_friction"]),
        joint_lower_rad=np.tile(lower, (8, 1)),
        joint_upper_rad=np.tile(upper, (8, 1)),
        joint_damping=float(joints.get("damping", 0.0)),
        joint_armature=float(joints.get("armature", 0.0)),
        joint_frictionloss=float(joints.get("frictionloss", 0.0)),
        stance_foot_radius_m=float(raw["stance"]["foot_radius_m"]),
        stance_body_height_m=float(raw["stance"]["body_height_m"]),
        lidar=LidarSpec(
            model=str(lid.get("model", "RPLidar A1")),
            mount_m=_array(lid["mount_m"], (3,), "lidar.mount_m"),
            mass_kg=float(lid["mass_kg"]),
            rate_hz=float(lid["rate_hz"]),
            samples_per_rev=int(lid["samples_per_rev"]),
            range_min_m=float(lid["range_min_m"]),
            range_max_m=float(lid["range_max_m"]),
            range_noise_m=float(lid["range_noise_m"]),
            dropout_prob=float(lid["dropout_prob"]),
            grazing_dropout_deg=float(lid["grazing_dropout_deg"]),
        ),
        servo=ServoModel(
            name=str(sm["name"]),
            stall_torque_nm=float(sm["stall_torque_nm"]),
            no_load_speed_rad_s=float(sm["no_load_speed_rad_s"]),
            position_gain_nm_per_rad=float(sm["position_gain_nm_per_rad"]),
            dampratio=float(sm.get("dampratio", 1.0)),
            pwm_frequency_hz=float(sm.get("pwm_frequency_hz", 50.0)),
        ),
        boards=boards,
        board_index=board_index,
        channel=channel,
        direction=direction,
        pulse_min_us=ones * float(defaults["pulse_min_us"]),
        pulse_max_us=ones * float(defaults["pulse_max_us"]),
        actuation_range_deg=ones * float(defaults["actuation_range_deg"]),
        joint_at_mid_rad=np.tile(np.deg2rad([float(mid[j]) for j in JOINT_NAMES]), (8, 1)),
        trim_deg=trim,
        gait_defaults=dict(gait),
        source=source,
    )
    try:
        desc.gait_params()  # the gait: section is checked here, at load time, not deep inside a run
    except ValueError as exc:
        raise ConfigError(f"robot description{' ' + str(source) if source else ''}: gait: {exc}") from None
    from spider.robot.faults import parse_faults  # here: faults.py reads this module's names

    return replace(desc, faults=parse_faults(faults_raw, desc.joint_limits_deg(), str(source) if source else None))


def load_description(path: str | Path | None = None) -> RobotDescription:
    """Load and validate a robot description YAML (default: models/spider.yaml)."""
    p = Path(path) if path is not None else DEFAULT_DESCRIPTION
    if not p.is_file():
        raise ConfigError(f"robot description not found: {p}")
    try:
        raw = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"robot description {p} is not valid YAML: {exc}") from exc
    if not isinstance(raw, dict):
        raise ConfigError(f"robot description {p} must be a mapping")
    try:
        return parse_description(raw, source=p)
    except (KeyError, TypeError, IndexError) as exc:
        raise ConfigError(f"robot description {p}: missing or malformed entry {exc}") from exc


def write_calibration(path: str | Path, trim_deg: np.ndarray) -> None:
    """Rewrite the ``calibration.trim_deg`` block of a description file in place, keeping the rest."""
    p = Path(path)
    trim = np.asarray(trim_deg, dtype=float)
    if trim.shape != (8, 3) or not np.all(np.isfinite(trim)):
        raise ConfigError("trims must be a finite (8, 3) array")
    lines = p.read_text().splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == "trim_deg:")
    except StopIteration as exc:
        raise ConfigError(f"{p} has no calibration.trim_deg block") from exc
    end = start + 1
    while end < len(lines) and lines[end].lstrip().startswith("- ["):
        end += 1
    rows = [f"    - [{', '.join(f'{v:g}' for v in row)}]" for row in trim]
    p.write_text("\n".join(lines[: start + 1] + rows + lines[end:]) + "\n")
    load_description(p)  # the file must still parse


def neutral_joints(desc: RobotDescription) -> np.ndarray:
    """Joint angles (8, 3) [rad] of the neutral standing pose (stance section of the description)."""
    geom = desc.geometry()
    q, ok = leg_ik(geom, neutral_feet(geom, desc.stance_foot_radius_m, desc.stance_body_height_m, desc.foot_radius_m))
    if not ok.all():
        raise ConfigError("robot description: the neutral stance is out of the legs' reach or joint limits")
    return q
