"""Diagnosis: replay the shadow twin's window under every single-fault hypothesis and rank them.

The window (spider/twin/window.py's ``TwinWindow``, read by attribute: the backends do not import
spider.twin) holds the joint targets the robot was sent, its servo power, the nominal shadow's
state at the window start and the estimator's poses. Each hypothesis is the nominal twin with one
fault switched on (spider_sim/faults.py's ``switch_on``, so every hypothesis is the same compiled
model with a few fields changed and ``mujoco.rollout`` can step them all in C threads):

    "L3.femur limp"     that servo holds no torque
    "L3.femur stuck"    that servo holds the joint's angle at the window start
    "L3 missing"        tibia and foot gone
    "left feet slip"    the four left feet (or right, or all eight) at sliding friction SLIP_SLIDING
    "obstacle front"    an unmapped slab in contact in front (left, right, back) of the body
    "nominal"           nothing wrong

The servo model is the twin's own: the ``pid`` actuators (slew limit, stall torque) are in the
model, the targets go through the ServoLayer's quantisation and are latched on 20 ms PWM periods
exactly as ``SimRobot.sleep_until`` does. What the window does not carry is the servo's slewing
setpoint (the actuator activation); it is rebuilt as the first target (the setpoint has caught up
with it whenever the servo is not at its speed limit), and the measured effect of that
choice is in docs/design.md ("Diagnosis").

Score (``log_likelihoods``, ``NoiseModel``): the predicted body motion relative to the window
start against the measured one (the estimator's poses relative to their first), at every tick,
under a Gaussian whose standard deviation grows with the time t since the start:

    sigma_xy(t)  = sqrt(est_m^2   + (drift_m_per_s * t)^2)
    sigma_yaw(t) = sqrt(est_rad^2 + (drift_rad_per_s * t)^2)

est_* is the estimator's jitter (SLAM-like: a few mm, a fraction of a degree); drift_* is the
nominal twin's own residual growth (measured by replaying nominal walks, docs/design.md). The
first estimate is as noisy as any other, so the anchor is a nuisance: a small SE(2) offset of the
predicted path, with the estimator's jitter as its prior, is fitted before scoring. Consecutive
ticks are not independent (SLAM corrects once per scan), so each counts for TICK_S / correlation_s
of a sample: this sets how sharp the probabilities are, not the ranking. Probabilities are the
softmax of the log-posteriors: the likelihood times a prior that gives 'nominal' NOMINAL_PRIOR and
shares the rest uniformly among the faults.

Second term (spider_sim/diagnosis_scan.py): the window's last full scan against the world each
hypothesis predicts around its replayed poses (the estimator's map, plus the hypothesis' slab): an
unmapped obstacle's echo is evidence for the obstacle hypotheses and against damage.

Cost (coarse to fine): every hypothesis is replayed for the first COARSE_S, and only the best
FINE_KEEP go on to the window's end; those far behind (PRUNE_MARGIN) stop at any checkpoint.
"""

from __future__ import annotations

import copy
import math
import threading
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import mujoco
import mujoco.rollout
import numpy as np

from spider.errors import ConfigError
from spider.robot.description import JOINT_NAMES, RobotDescription
from spider.robot.faults import Fault
from spider.robot.hal import TICK_S
from spider.robot.servo import ServoLayer
from spider_sim import diagnosis_scan
from spider_sim import faults as fault_model
from spider_sim.faults import FaultSites
from spider_sim.scene import PREFIX, SceneIds, build_scene_spec, scene_ids
from spider_sim.spider_model import ACTUATOR_GROUP

SLIP_SLIDING = 0.2  # a slipping foot's sliding friction in the hypotheses (the intact rubber foot: 1.0)
SIDES = ("front", "left", "right", "back")  # where an unmapped obstacle can touch, in the body frame at the window start
SIDE_DIRECTIONS = {"front": 0.0, "left": math.pi / 2, "right": -math.pi / 2, "back": math.pi}
OBSTACLE_HALF_M = (0.05, 0.5, 0.25)  # the hypothesis' obstacle: a slab 10 cm thick, 1 m wide, 0.5 m high
OBSTACLE_MARGIN_M = 0.005  # gap between the body's reach (plus the measured progress) and the slab
OBSTACLE_VARIANTS = 5  # distances tried per side when the robot went that way (0, 1/4, ... 1 of the progress)
OBSTACLE_STEP_M = 0.02  # ... by more than this (estimator jitter and gait sway stay below); else one, at the progress
PARKED_M = 1000.0  # where the slab waits in hypotheses without an obstacle
NOMINAL_PRIOR = 0.1  # prior of 'nominal' (about 7 times a single fault's among 63): hypotheses the window
#   cannot tell from nominal (an obstacle behind a robot walking forward) lose to it
MIN_TICKS = 10  # a window shorter than this (0.2 s) says nothing
CHECKPOINT_S = 1.0  # the replay runs in pieces this long (bounded memory); ``diagnose`` drops the hopeless then
PRUNE_MARGIN = 30.0  # ... those this far (in log-posterior) below the best so far: p < 1e-13 by then
COARSE_S = 2.0  # coarse to fine: every hypothesis is replayed this long (two gait cycles), then only ...
FINE_KEEP = 16  # ... the best this many go on to the window's end (docs/design.md, "Diagnosis": what it costs and loses)


@dataclass(frozen=True)
class Hypothesis:
    """One explanation of the window: ``faults`` switched on in the nominal twin, or an obstacle on ``obstacle``'s side."""

    label: str
    faults: tuple[Fault, ...] = ()
    obstacle: str | None = None  # one of SIDES
    beyond: float = 1.0  # the obstacle's distance: the body's reach plus this fraction of the measured progress that way


@dataclass
class _Scene:
    """The rollout's scene: the nominal robot on a flat floor, with one obstacle slab (parked far away)."""

    model: mujoco.MjModel
    ids: SceneIds
    sites: FaultSites
    slab: int  # geom id of the obstacle slab
    faults: tuple[Fault, ...]  # the description's, switched on in ``model`` (the mid-run form: one size signature)


_scenes: dict[int, tuple[RobotDescription, _Scene]] = {}
_scenes_lock = threading.Lock()


def _scene(description: RobotDescription) -> _Scene:
    """Built once per description (compiling costs ~50 ms; a diagnosis copies the model)."""
    with _scenes_lock:
        hit = _scenes.get(id(description))
        if hit is not None and hit[0] is description:
            return hit[1]
        nominal = description.with_faults(None)  # faults are switched on in the compiled model, below and per hypothesis
        spec, spawn = build_scene_spec(nominal, None)
        # built turned (any angle but 0): a geom built in its body's orientation keeps it (MuJoCo's
        # geom_sameframe), and the slab is turned per hypothesis in the compiled model
        spec.worldbody.add_geom(name="diagnosis_obstacle", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(OBSTACLE_HALF_M),
                                pos=[PARKED_M, PARKED_M, OBSTACLE_HALF_M[2]], quat=[math.cos(0.25), 0.0, 0.0, math.sin(0.25)], group=0)
        model = spec.compile()
        ids = scene_ids(model, nominal, spawn)
        tibias = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{PREFIX}{leg}_tibia") for leg in nominal.leg_names])
        slab = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "diagnosis_obstacle")
        scene = _Scene(model, ids, FaultSites(ids.actuator, tibias, ids.foot_geom), slab, tuple(description.faults))
        data = mujoco.MjData(model)
        for fault in scene.faults:  # the description's own faults act in every hypothesis
            fault_model.switch_on(model, data, scene.sites, fault)
        if len(_scenes) > 8:
            _scenes.clear()
        _scenes[id(description)] = (description, scene)
        return scene


# -- the window ---------------------------------------------------------------------------------
def _array(window: Any, name: str) -> np.ndarray:
    if not hasattr(window, name):
        raise ConfigError(f"diagnosis: the window has no '{name}' (a spider.twin.window.TwinWindow is expected)")
    try:
        out = np.asarray(getattr(window, name), dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"diagnosis: window.{name} is not numeric") from None
    if not np.all(np.isfinite(out)):
        raise ConfigError(f"diagnosis: window.{name} has NaN or infinite values")
    return out


def check_window(description: RobotDescription, window: Any) -> dict[str, np.ndarray]:
    """The window's arrays, checked against the twin; one ConfigError naming the bad field."""
    scene = _scene(description)
    m = scene.model
    t = _array(window, "t")
    if t.ndim != 1 or len(t) < MIN_TICKS:
        raise ConfigError(f"diagnosis: window.t must be (T,) with T >= {MIN_TICKS} ticks, got shape {t.shape}")
    if np.any(np.diff(t) <= 0):
        raise ConfigError("diagnosis: window.t must increase strictly")
    n = len(t)
    shapes = {"q_targets": (n, 8, 3), "est_poses": (n, 3), "start_qpos": (m.nq,), "start_qvel": (m.nv,)}
    out = {"t": t}
    for name, shape in shapes.items():
        arr = _array(window, name)
        if arr.shape != shape:
            raise ConfigError(f"diagnosis: window.{name} must have shape {shape}, got {arr.shape}")
        out[name] = arr
    powered = np.asarray(getattr(window, "powered", None))
    if powered.shape != (n,):
        raise ConfigError(f"diagnosis: window.powered must have shape ({n},), got {powered.shape}")
    out["powered"] = powered.astype(bool)
    return out


# -- the hypotheses ----------------------------------------------------------------------------
def default_hypotheses(description: RobotDescription, window: Any) -> list[Hypothesis]:
    """Each servo limp, each servo stuck at its angle at the window start, each leg missing, low foot
    friction on the left, the right and all feet, an unmapped obstacle in contact (front, left, right,
    back), plus 'nominal': 64 labels for a description without faults. An obstacle on a side the
    robot went more than OBSTACLE_STEP_M towards is tried at OBSTACLE_VARIANTS distances, entries
    sharing its label (``diagnose`` sums them into one answer).

    Hypotheses that would double a fault the description already has are left out (the twin
    believes in the description: its faults act in every hypothesis).
    """
    w = check_window(description, window)
    ids = _scene(description).ids
    lo, hi = np.rad2deg(description.joint_lower_rad), np.rad2deg(description.joint_upper_rad)
    taken = {f.target for f in description.faults}
    out: list[Hypothesis] = [Hypothesis("nominal")]
    for i, leg in enumerate(description.leg_names):
        for k, joint in enumerate(JOINT_NAMES):
            if f"{leg}.{joint}" in taken:
                continue
            at = float(np.clip(np.rad2deg(w["start_qpos"][ids.joint_qpos[i, k]]), lo[i, k], hi[i, k]))
            out.append(Hypothesis(f"{leg}.{joint} limp", (Fault("limp", leg, joint),)))
            out.append(Hypothesis(f"{leg}.{joint} stuck", (Fault("stuck", leg, joint, at),)))
    for leg in description.leg_names:
        if leg not in taken:
            out.append(Hypothesis(f"{leg} missing", (Fault("missing", leg),)))
    for side, prefix in (("left", "L"), ("right", "R"), ("all", "")):
        legs = [leg for leg in description.leg_names if leg.startswith(prefix) and leg not in taken]
        if legs:
            out.append(Hypothesis(f"{side} feet slip", tuple(Fault("friction", leg, None, SLIP_SLIDING) for leg in legs)))
    for side in SIDES:  # where along its way the robot met it: variants of one label, weighed as one
        fractions = np.linspace(0.0, 1.0, OBSTACLE_VARIANTS) if _progress(w, side) > OBSTACLE_STEP_M else [1.0]
        out += [Hypothesis(f"obstacle {side}", obstacle=side, beyond=float(f)) for f in fractions]
    return out


def _progress(w: dict[str, np.ndarray], side: str) -> float:
    """The farthest the estimator saw the body go towards ``side`` of its start pose [m]."""
    way = np.array([math.cos(SIDE_DIRECTIONS[side]), math.sin(SIDE_DIRECTIONS[side])])
    return max(0.0, float(np.max(relative_motion(w["est_poses"])[:, :2] @ way)))


hypotheses = default_hypotheses  # the shadow twin's name for it; ``diagnose`` takes a list under the same name


# -- replay ------------------------------------------------------------------------------------
def _yaw(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(quat, -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def relative_motion(poses: np.ndarray) -> np.ndarray:
    """(..., T, 3) SE(2) poses -> each relative to the first, in the first's frame (dx, dy, dyaw)."""
    d = poses - poses[..., :1, :]
    c, s = np.cos(poses[..., :1, 2]), np.sin(poses[..., :1, 2])
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], np.angle(np.exp(1j * d[..., 2]))], axis=-1)


def _controls(description: RobotDescription, w: dict[str, np.ndarray], steps: int, dt: float, latch: int, scene: _Scene) -> np.ndarray:
    """(steps, nu) setpoints: each tick's quantised target, latched at the PWM period it was sent in."""
    servo = ServoLayer(description)
    quantised = np.stack([servo.ticks_to_joints(servo.joints_to_ticks(q)) for q in w["q_targets"]])
    period_start = w["t"][0] + (np.arange(steps) // latch) * latch * dt
    tick = np.clip(np.searchsorted(w["t"], period_start + 1e-9, side="right") - 1, 0, len(w["t"]) - 1)
    ctrl = np.zeros((steps, scene.model.nu))
    ctrl[:, scene.ids.ctrl.ravel()] = quantised[tick].reshape(steps, -1)
    return ctrl


def body_reach(model: mujoco.MjModel, data: mujoco.MjData, ids: SceneIds, heading: float) -> float:
    """How far the robot's colliding geoms (feet, body box, lidar) reach from the body centre along ``heading`` [m]."""
    robot_bodies = np.flatnonzero(model.body_rootid == model.body_rootid[ids.body])
    g = np.flatnonzero(np.isin(model.geom_bodyid, robot_bodies) & (model.geom_contype != 0))
    u = np.array([math.cos(heading), math.sin(heading)])
    centres = data.geom_xpos[g, :2] - data.xpos[ids.body, :2]
    return float(np.max(centres @ u + model.geom_rbound[g]))


def slab_pose(model: mujoco.MjModel, scene: _Scene, side: str, beyond: float, w: dict[str, np.ndarray]) -> tuple[float, float, float]:
    """The slab's centre and heading (x, y, heading) in the world on ``side``: the robot's reach there plus
    ``beyond`` x the farthest the estimator saw it go that way."""
    data = mujoco.MjData(model)
    data.qpos[:] = w["start_qpos"]
    mujoco.mj_kinematics(model, data)
    x0, y0 = data.xpos[scene.ids.body, :2]
    heading = float(_yaw(data.xquat[scene.ids.body])) + SIDE_DIRECTIONS[side]
    d = body_reach(model, data, scene.ids, heading) + beyond * _progress(w, side) + OBSTACLE_MARGIN_M + OBSTACLE_HALF_M[0]
    return float(x0 + d * math.cos(heading)), float(y0 + d * math.sin(heading)), heading


def _place_slab(model: mujoco.MjModel, scene: _Scene, side: str, beyond: float, w: dict[str, np.ndarray]) -> None:
    x, y, heading = slab_pose(model, scene, side, beyond, w)
    model.geom_pos[scene.slab] = (x, y, OBSTACLE_HALF_M[2])
    model.geom_quat[scene.slab] = (math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2))


def _initial_state(model: mujoco.MjModel, scene: _Scene, w: dict[str, np.ndarray], hyp: Hypothesis) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[:] = w["start_qpos"]
    data.qvel[:] = w["start_qvel"]
    servo_held = w["q_targets"][0] if w["powered"][0] else data.qpos[scene.ids.joint_qpos]
    data.act[scene.ids.act] = servo_held
    for f in scene.faults + hyp.faults:
        if f.kind == "stuck":  # the burnt servo holds its angle
            data.act[scene.ids.act[f.leg_index, f.joint_index]] = math.radians(f.value)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    return state


def hypothesis_model(description: RobotDescription, hyp: Hypothesis, window: Any) -> mujoco.MjModel:
    """The nominal rollout model with ``hyp`` switched on (what ``diagnose`` replays; a viewer can load it)."""
    return _build(_scene(description), hyp, check_window(description, window))


def _build(scene: _Scene, hyp: Hypothesis, w: dict[str, np.ndarray]) -> mujoco.MjModel:
    model = copy.copy(scene.model)
    data = mujoco.MjData(model)
    for f in hyp.faults:
        fault_model.switch_on(model, data, scene.sites, f)
    if hyp.obstacle is not None:
        _place_slab(model, scene, hyp.obstacle, hyp.beyond, w)
    return model


def replay(description: RobotDescription, window: Any, hyps: Sequence[Hypothesis], workers: int = 2,
           checkpoint: Callable[[int, np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """Predicted body poses (H, T, 3) at the window's ticks under each hypothesis, from its start state.

    ``checkpoint(k, poses)``, asked every CHECKPOINT_S with the poses of the first k ticks (H, k, 3),
    returns which hypotheses to go on with (H,) bool; the others stop there (NaN from then on).
    """
    w = check_window(description, window)
    scene = _scene(description)
    dt = float(scene.model.opt.timestep)
    latch = max(1, round(TICK_S / dt))
    offsets = np.round((w["t"] - w["t"][0]) / dt).astype(int)  # physics step of each tick
    steps = int(offsets[-1])
    models = [_build(scene, h, w) for h in hyps]
    states = np.stack([_initial_state(m, scene, w, h) for m, h in zip(models, hyps)])
    ctrl = _controls(description, w, steps, dt, latch, scene)
    # servo power: one rollout per run of ticks at the same power (the model option cannot change mid-rollout)
    step_power = w["powered"][np.clip(np.searchsorted(offsets, np.arange(steps), side="right") - 1, 0, len(offsets) - 1)]
    power_cuts = {int(j) for j in np.flatnonzero(np.diff(step_power)) + 1}
    every = max(1, round(CHECKPOINT_S / dt))  # pieces end at ticks, so the poses a checkpoint is asked about are all there
    checks = {int(offsets[np.searchsorted(offsets, j)]) for j in range(every, steps, every)} - {steps}
    cuts = sorted({0, steps} | power_cuts | checks)
    nstate = states.shape[1]
    root = 1 + scene.ids.root_qpos  # FULLPHYSICS: time, qpos, qvel, act
    poses = np.full((len(hyps), steps + 1, 3), np.nan)
    poses[:, 0] = _pose(states, root)
    act0 = 1 + scene.model.nq + scene.model.nv
    alive = np.arange(len(hyps))
    datas = [mujoco.MjData(models[0]) for _ in range(max(1, workers))]
    with mujoco.rollout.Rollout(nthread=max(1, workers) if workers > 1 else 0) as pool:
        for a, b in zip(cuts[:-1], cuts[1:]):
            on = bool(step_power[a])
            for m in models:
                m.opt.disableactuator = 0 if on else (1 << ACTUATOR_GROUP)
            if on and a in power_cuts:  # power on: the servos hold where the horns are (SimRobot.set_servo_power)
                states[:, act0 + scene.ids.act.ravel()] = states[:, 1 + scene.ids.joint_qpos.ravel()]
            out = np.empty((len(alive), b - a, nstate))
            pool.rollout([models[i] for i in alive], datas, states, ctrl[None, a:b], state=out)
            poses[alive, a + 1:b + 1] = _pose(out, root)
            states = out[:, -1].copy()
            if b in checks and checkpoint is not None:
                k = int(np.searchsorted(offsets, b)) + 1
                keep = np.asarray(checkpoint(k, poses[:, offsets[:k]]), dtype=bool)[alive]
                alive, states = alive[keep], states[keep]
                if len(alive) == 0:
                    break
    bad = ~np.all(np.isfinite(poses[:, offsets]), axis=(1, 2))
    out_poses = poses[:, offsets]
    out_poses[bad & np.isin(np.arange(len(hyps)), alive)] = np.nan  # a replay that blew up explains nothing
    return out_poses


def _pose(states: np.ndarray, root: int) -> np.ndarray:
    return np.stack([states[..., root], states[..., root + 1], _yaw(states[..., root + 3:root + 7])], axis=-1)


@dataclass(frozen=True)
class NoiseModel:
    """How far the measured motion may stray from the right hypothesis' prediction (see the module docstring)."""

    est_m: float = 0.003  # estimator jitter per axis, per tick [m]
    est_rad: float = math.radians(0.3)  # estimator heading jitter [rad]
    drift_m_per_s: float = 0.0005  # the nominal twin's residual growth [m/s]
    drift_rad_per_s: float = math.radians(0.02)  # [rad/s]
    correlation_s: float = 0.2  # one independent sample per this much time (a 5.5 Hz lidar's scan period)


SIM_NOISE = NoiseModel()  # measured in the twin (docs/design.md, "Diagnosis")


def log_likelihoods(predicted: np.ndarray, t: np.ndarray, est_poses: np.ndarray, noise: NoiseModel = SIM_NOISE) -> np.ndarray:
    """(H,) log-likelihood of the measured relative motion under each hypothesis' predicted poses (H, T, 3).

    The start pose is a nuisance: the prediction starts at the shadow's anchor, the measurement at
    its first (noisy) estimate. A small SE(2) offset of the predicted path (prior: the estimator's
    jitter) is fitted in closed form (one Gauss-Newton step, exact in translation) and the residual
    scored after it, so one noisy first pose does not bias every tick.
    """
    pred = relative_motion(predicted)  # (H, T, 3)
    r0 = pred - relative_motion(est_poses)[None]
    r0[..., 2] = np.angle(np.exp(1j * r0[..., 2]))
    age = t - t[0]
    weight = np.diff(t, prepend=t[0] - (t[1] - t[0])) / noise.correlation_s
    w_xy = weight / (noise.est_m ** 2 + (noise.drift_m_per_s * age) ** 2)  # (T,)
    w_yaw = weight / (noise.est_rad ** 2 + (noise.drift_rad_per_s * age) ** 2)
    # r(a) = r0 + J a, a = (ax, ay, atheta): J = [[1, 0, -y], [0, 1, x], [0, 0, 1]]
    x, y = pred[..., 0], pred[..., 1]
    H = np.zeros(pred.shape[:1] + (3, 3))
    H[:, 0, 0] = H[:, 1, 1] = np.sum(w_xy)
    H[:, 0, 2] = H[:, 2, 0] = -np.sum(w_xy * y, axis=1)
    H[:, 1, 2] = H[:, 2, 1] = np.sum(w_xy * x, axis=1)
    H[:, 2, 2] = np.sum(w_xy * (x * x + y * y), axis=1) + np.sum(w_yaw)
    H += np.diag([1 / noise.est_m ** 2, 1 / noise.est_m ** 2, 1 / noise.est_rad ** 2])  # the prior on the offset
    g = np.stack([np.sum(w_xy * r0[..., 0], axis=1), np.sum(w_xy * r0[..., 1], axis=1),
                  np.sum(w_xy * (-y * r0[..., 0] + x * r0[..., 1]), axis=1) + np.sum(w_yaw * r0[..., 2], axis=1)], axis=1)
    ok = np.all(np.isfinite(g), axis=1)
    a = np.zeros_like(g)
    a[ok] = -np.linalg.solve(H[ok], g[ok][..., None])[..., 0]
    r = r0 + np.stack([a[:, None, 0] - a[:, None, 2] * y, a[:, None, 1] + a[:, None, 2] * x,
                       np.broadcast_to(a[:, None, 2], x.shape)], axis=-1)
    chi2 = np.sum(w_xy * (r[..., 0] ** 2 + r[..., 1] ** 2) + w_yaw * r[..., 2] ** 2, axis=1)
    chi2 += (a[:, 0] ** 2 + a[:, 1] ** 2) / noise.est_m ** 2 + a[:, 2] ** 2 / noise.est_rad ** 2
    out = -0.5 * chi2
    return np.where(np.isfinite(out) & ok, out, -np.inf)


def log_prior(hyps: Sequence[Hypothesis]) -> np.ndarray:
    """(H,) log prior: 'nominal' NOMINAL_PRIOR, the other labels share what is left; a label's variants split its share.

    A tie goes to the simpler answer.
    """
    labels = [h.label for h in hyps]
    nominal = np.array([not h.faults and h.obstacle is None for h in hyps])
    count = np.array([labels.count(label) for label in labels], dtype=float)
    n_nominal, n_other = len(set(np.array(labels)[nominal])), len(set(np.array(labels)[~nominal]))
    if n_nominal == 0 or n_other == 0:
        return -np.log(len(set(labels)) * count)
    return np.where(nominal, math.log(NOMINAL_PRIOR / n_nominal), math.log((1 - NOMINAL_PRIOR) / n_other)) - np.log(count)


def scan_terms(description: RobotDescription, window: Any, hyps: Sequence[Hypothesis], predicted: np.ndarray) -> np.ndarray:
    """(H,) the scan term (spider_sim/diagnosis_scan.py) of the window's last full scan under each hypothesis'
    predicted poses (H, T, 3); zeros when the window has no such scan or no map."""
    w = check_window(description, window)
    scan = diagnosis_scan.last_scan(tuple(getattr(window, "scans", ()) or ()), w["t"])
    grid = getattr(window, "grid", None)
    if scan is None or grid is None:  # without the map a wall not yet mapped and a new obstacle look alike: no term
        return np.zeros(len(hyps))
    scene = _scene(description)
    slabs = [None if h.obstacle is None else slab_pose(scene.model, scene, h.obstacle, h.beyond, w) for h in hyps]
    lidar = description.lidar
    return diagnosis_scan.scan_log_likelihoods(scan, w["t"], predicted, slabs, diagnosis_scan.distance_field(grid),
                                               np.asarray(lidar.mount_m, dtype=float), float(lidar.range_min_m),
                                               float(lidar.range_max_m), OBSTACLE_HALF_M)


def diagnose(description: RobotDescription, window: Any, hypotheses: Sequence[Hypothesis] | None = None,
             workers: int = 2, noise: NoiseModel = SIM_NOISE, scans: bool = True) -> list[tuple[str, float]]:
    """Ranked [(label, probability)], best first, probabilities summing to 1.

    Labels as "L3.femur limp", "L3.tibia stuck", "L3 missing", "left feet slip", "obstacle front",
    "nominal". ``workers``: rollout threads (1: on the calling thread). ``noise``: the twin's
    noise against the robot (the default is the sim's, SIM_NOISE; a real robot's is larger). ``scans``:
    add the scan term when the window has scans (False: the motion alone).
    """
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ConfigError(f"diagnosis: workers must be an integer >= 1, got {workers!r}")
    hyps = list(default_hypotheses(description, window) if hypotheses is None else hypotheses)
    if not hyps or not all(isinstance(h, Hypothesis) for h in hyps):
        raise ConfigError("diagnosis: hypotheses must be a non-empty list of Hypothesis")
    w = check_window(description, window)
    scans = scans and bool(getattr(window, "scans", ()))
    prior = log_prior(hyps)
    partial = np.full(len(hyps), -np.inf)  # each hypothesis' log-posterior when last asked

    def prune(k: int, poses: np.ndarray) -> np.ndarray:
        going = np.all(np.isfinite(poses[:, -1]), axis=1)
        score = np.full(len(hyps), -np.inf)
        score[going] = log_likelihoods(poses[going], w["t"][:k], w["est_poses"][:k], noise) + prior[going]
        partial[going] = score[going]
        keep = going & (score >= np.max(score) - PRUNE_MARGIN)
        if w["t"][k - 1] - w["t"][0] >= COARSE_S - 1e-9 and keep.sum() > FINE_KEEP:  # the fine pass: the best few only
            keep &= score >= np.sort(score)[-FINE_KEEP]
        return keep

    predicted = replay(description, window, hyps, workers, checkpoint=prune if PRUNE_MARGIN is not None else None)
    finished = np.all(np.isfinite(predicted), axis=(1, 2))
    ll = np.full(len(hyps), -np.inf)
    if finished.any():
        ll[finished] = log_likelihoods(predicted[finished], w["t"], w["est_poses"], noise) + prior[finished]
        if scans:
            ll[finished] += scan_terms(description, window, [h for h, f in zip(hyps, finished) if f], predicted[finished])
    labels = list(dict.fromkeys(h.label for h in hyps))  # a label's variants (obstacle distances) are one answer
    of = np.array([labels.index(h.label) for h in hyps])
    if not np.any(np.isfinite(ll)):
        p = np.full(len(labels), 1.0 / len(labels))
    else:
        p = np.bincount(of, weights=np.exp(ll - np.max(ll)), minlength=len(labels))
        p /= p.sum()
    done = np.bincount(of, weights=finished, minlength=len(labels)) > 0
    best_partial = np.full(len(labels), -np.inf)
    np.maximum.at(best_partial, of, partial)
    # best first; the pruned (p = 0) after the rest, by how well they did until they stopped
    order = np.lexsort((-np.where(done, -np.inf, best_partial), -np.where(done, p, -np.inf)))
    return [(labels[i], float(p[i])) for i in order]
