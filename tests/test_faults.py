"""Faults in the robot description (spider/robot/faults.py), honoured by the twin (spider_sim/faults.py).

Each kind is measured in the sim against the intact twin doing the same thing; bad entries each
give one clean error; the real backend refuses a damaged description; the envs and the dm task
take ``faults=``; the CLI runs a damaged twin end to end.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import yaml

import spider_sim  # noqa: F401  (registers the envs)
from gait.engine import GaitEngine
from spider.errors import ConfigError
from spider.paths import DEFAULT_DESCRIPTION
from spider.robot.description import load_description, neutral_joints
from spider.robot.faults import Fault, parse_faults
from spider.runtime.drive import drive, power_on
from spider.runtime.vocabulary import forward
from spider_real.emulators.pca9685_bus import FakeI2CBus
from spider_real.robot import RealRobot
from spider_sim.faults import HORN_MASS_KG
from spider_sim.robot import SimRobot

ROOT = Path(__file__).resolve().parents[1]
DESC = load_description()
Q0 = neutral_joints(DESC)
STALL = DESC.servo.stall_torque_nm
LEGS = DESC.leg_names
ISSUE_FAULTS = [  # the issue's schema, entry for entry
    {"servo": "L2.femur", "kind": "limp"},
    {"servo": "L2.tibia", "kind": "stuck", "at_deg": -60},
    {"servo": "R1.coxa", "kind": "weak", "torque_fraction": 0.3},
    {"servo": "R1.femur", "kind": "slow", "speed_fraction": 0.5},
    {"servo": "L1.femur", "kind": "offset", "offset_deg": 8},
    {"leg": "R3", "kind": "missing"},
    {"leg": "L4", "kind": "friction", "sliding": 0.3},
]
REFUSAL = "faults describe a twin's robot; the real backend takes a description without a faults: section"


def write_description(path: Path, faults) -> Path:
    raw = yaml.safe_load(DEFAULT_DESCRIPTION.read_text())
    raw["faults"] = faults
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def standing(faults=(), settle_s: float = 1.5) -> SimRobot:
    robot = SimRobot(world=None, lidar=False, description=DESC.with_faults(faults))
    robot.set_servo_power(True)
    robot.command_joints(Q0)
    robot.sleep_until(settle_s)
    return robot


def move(robot: SimRobot, leg: int, joint: int, delta_deg: float, duration_s: float = 1.0) -> dict[str, float]:
    """Command one joint ``delta_deg`` from the stance and watch it every physics step."""
    q = Q0.copy()
    q[leg, joint] += np.deg2rad(delta_deg)
    start = float(robot.joint_positions()[leg, joint])
    robot.command_joints(q)
    peak_speed = peak_torque = 0.0
    end = robot.now() + duration_s
    while robot.now() < end - 1e-9:
        robot.sleep_until(robot.now() + robot.dt)
        peak_speed = max(peak_speed, abs(float(robot.joint_velocities()[leg, joint])))
        peak_torque = max(peak_torque, abs(float(robot.actuator_torques()[leg, joint])))
    return {"moved_deg": float(np.rad2deg(robot.joint_positions()[leg, joint] - start)), "peak_speed": peak_speed,
            "peak_torque": peak_torque, "at_deg": float(np.rad2deg(robot.joint_positions()[leg, joint]))}


# -- the description ------------------------------------------------------------------------------
def test_the_issue_schema_loads_from_a_file_into_typed_faults(tmp_path):
    desc = load_description(write_description(tmp_path / "damaged.yaml", ISSUE_FAULTS))
    assert [str(f) for f in desc.faults] == [
        "L2.femur limp", "L2.tibia stuck at_deg=-60", "R1.coxa weak torque_fraction=0.3", "R1.femur slow speed_fraction=0.5",
        "L1.femur offset offset_deg=8", "R3 missing", "L4 friction sliding=0.3"]
    assert desc.faults[1] == Fault(kind="stuck", leg="L2", joint="tibia", value=-60.0)
    assert (desc.faults[1].leg_index, desc.faults[1].joint_index) == (1, 2)
    assert [f.to_dict() for f in desc.faults] == ISSUE_FAULTS
    assert DESC.faults == () and load_description().with_faults(ISSUE_FAULTS).faults == desc.faults


BAD = [  # (entry, what the error says after "faults[0] {entry}: ")
    ({"servo": "L2.femur", "kind": "lamp"}, "unknown kind 'lamp'; choose one of: limp, stuck, weak, slow, offset, missing, friction"),
    ({"servo": "L2.femur"}, "missing 'kind'"),
    ({"servo": "L5.femur", "kind": "limp"}, "unknown leg 'L5' in servo 'L5.femur'"),
    ({"servo": "L2.knee", "kind": "limp"}, "unknown joint 'knee' in servo 'L2.knee'"),
    ({"servo": "L2", "kind": "limp"}, "unknown joint '' in servo 'L2'"),
    ({"leg": "X3", "kind": "missing"}, "unknown leg 'X3'"),
    ({"servo": "L2.femur", "kind": "limp", "at_deg": 3}, "unknown key 'at_deg' for kind limp"),
    ({"servo": "L2.femur", "kind": "limp", "colour": "red"}, "unknown key 'colour' for kind limp"),
    ({"leg": "L2", "kind": "limp"}, "unknown key 'leg' for kind limp"),
    ({"servo": "R3.tibia", "kind": "missing"}, "unknown key 'servo' for kind missing"),
    ({"kind": "missing"}, "kind missing names a leg"),
    ({"servo": "L2.tibia", "kind": "stuck"}, "kind stuck needs 'at_deg'"),
    ({"servo": "L2.tibia", "kind": "stuck", "at_deg": -170}, "at_deg -170 is outside the tibia's limits [-165, -15] deg"),
    ({"servo": "L2.tibia", "kind": "stuck", "at_deg": "low"}, "at_deg must be a finite number, got 'low'"),
    ({"servo": "R1.coxa", "kind": "weak", "torque_fraction": 0.0}, "torque_fraction 0 is out of range (0, 1]"),
    ({"servo": "R1.coxa", "kind": "weak", "torque_fraction": 1.5}, "torque_fraction 1.5 is out of range (0, 1]"),
    ({"servo": "R1.femur", "kind": "slow", "speed_fraction": -0.5}, "speed_fraction -0.5 is out of range (0, 1]"),
    ({"servo": "R1.femur", "kind": "slow", "speed_fraction": float("nan")}, "speed_fraction must be a finite number"),
    ({"servo": "L1.femur", "kind": "offset", "offset_deg": 60}, "offset_deg 60 is out of range [-45, 45]"),
    ({"leg": "L4", "kind": "friction", "sliding": 0}, "sliding 0 is out of range (0, 2]"),
    ({"leg": "L4", "kind": "friction"}, "kind friction needs 'sliding'"),
    ("L2.femur limp", "a fault is a mapping like {servo: L2.femur, kind: limp}"),
]


@pytest.mark.parametrize("entry, why", BAD, ids=[why.split("'")[0].split(" ")[0] + f"-{i}" for i, (_, why) in enumerate(BAD)])
def test_a_bad_entry_is_one_config_error_naming_the_file_and_the_entry(tmp_path, entry, why):
    path = write_description(tmp_path / "spider.yaml", [entry])
    with pytest.raises(ConfigError) as err:
        load_description(path)
    shown = "{" + ", ".join(f"{k}: {v}" for k, v in entry.items()) + "}" if isinstance(entry, dict) else repr(entry)
    assert str(err.value).startswith(f"robot description {path}: faults[0] {shown}: {why}"), str(err.value)


def test_two_faults_on_one_servo_or_leg_and_a_non_list_section_are_refused(tmp_path):
    path = write_description(tmp_path / "spider.yaml", [{"leg": "R3", "kind": "missing"}, {"leg": "R3", "kind": "friction", "sliding": 0.5}])
    with pytest.raises(ConfigError, match=r"faults\[1\] \{leg: R3, kind: friction, sliding: 0.5\}: R3 already has a fault \(faults\[0\]\)"):
        load_description(path)
    path = write_description(tmp_path / "spider.yaml", {"servo": "L2.femur", "kind": "limp"})
    with pytest.raises(ConfigError, match=f"robot description {path}: faults must be a list"):
        load_description(path)
    # a missing leg's tibia servo (on the femur) still exists: it may carry its own fault
    assert len(parse_faults([{"leg": "R3", "kind": "missing"}, {"servo": "R3.tibia", "kind": "limp"}])) == 2


def test_a_bad_fault_on_the_command_line_is_one_error_line_and_nothing_runs(tmp_path):
    bad = write_description(tmp_path / "spider.yaml", [{"servo": "L2.femur", "kind": "lamp"}])
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-m", "spider.cli.main", "run", "--description", str(bad), "--duration", "1",
                           "--out", str(tmp_path / "out"), "--quiet"], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.strip().splitlines() == [
        f"spider run: error: robot description {bad}: faults[0] {{servo: L2.femur, kind: lamp}}: unknown kind 'lamp'; "
        "choose one of: limp, stuck, weak, slow, offset, missing, friction"]
    assert not (tmp_path / "out").exists()


# -- the twin: each kind does what it says ----------------------------------------------------------
def test_a_limp_servo_holds_no_torque_and_its_joint_does_not_follow_a_command():
    intact = move(standing(), 1, 1, +40)
    limp = move(standing([{"servo": "L2.femur", "kind": "limp"}]), 1, 1, +40)
    assert intact["moved_deg"] > 35  # the intact femur lifts the leg
    assert abs(limp["moved_deg"]) < 3 and limp["peak_torque"] == 0.0, limp


def test_a_lifted_leg_whose_femur_goes_limp_falls_under_its_own_weight():
    """Lift L2 (femur +40 deg), then its femur servo strips: the leg drops; the intact one stays up."""
    def femur_after_s(limp: bool) -> float:
        robot = standing()
        move(robot, 1, 1, +40)
        lifted = float(np.rad2deg(robot.joint_positions()[1, 1]))
        if limp:
            robot.inject_fault({"servo": "L2.femur", "kind": "limp"})
        robot.sleep_until(robot.now() + 1.0)
        return float(np.rad2deg(robot.joint_positions()[1, 1])) - lifted

    assert abs(femur_after_s(False)) < 1
    assert femur_after_s(True) < -20


def test_a_stuck_servo_holds_its_angle_against_commands():
    robot = standing([{"servo": "L2.tibia", "kind": "stuck", "at_deg": -60}])
    assert robot.joint_positions()[1, 2] == pytest.approx(np.deg2rad(-60), abs=np.deg2rad(0.5))
    for delta in (-40, +40):
        got = move(robot, 1, 2, delta)
        assert got["at_deg"] == pytest.approx(-60, abs=0.5), got
        assert robot.servo_targets()[1, 2] == pytest.approx(Q0[1, 2] + np.deg2rad(delta), abs=0.01)  # it was told
    intact = move(standing(), 1, 2, -40)
    assert intact["moved_deg"] < -35


def test_a_weak_servo_reaches_only_its_fraction_of_the_stall_torque():
    intact = move(standing(), 4, 0, +40)  # R1 coxa swings a foot that stands on the floor
    weak = move(standing([{"servo": "R1.coxa", "kind": "weak", "torque_fraction": 0.3}]), 4, 0, +40)
    assert intact["peak_torque"] > 0.9 * STALL
    assert weak["peak_torque"] <= 0.3 * STALL + 1e-9 and weak["peak_torque"] > 0.25 * STALL
    assert weak["moved_deg"] < intact["moved_deg"] - 5


def test_a_slow_servo_moves_at_its_fraction_of_the_no_load_speed():
    intact = move(standing(), 4, 1, +40)
    slow = move(standing([{"servo": "R1.femur", "kind": "slow", "speed_fraction": 0.5}]), 4, 1, +40)
    assert intact["peak_speed"] == pytest.approx(DESC.servo.no_load_speed_rad_s, rel=0.1)
    assert slow["peak_speed"] / intact["peak_speed"] == pytest.approx(0.5, abs=0.05)
    assert slow["moved_deg"] == pytest.approx(intact["moved_deg"], abs=1.0)  # it gets there, later


def test_an_offset_servo_sits_at_its_offset_from_what_it_is_told():
    def error_deg(robot):
        return float(np.rad2deg(robot.joint_positions()[0, 1] - robot.servo_targets()[0, 1]))

    intact, offset = standing(), standing([{"servo": "L1.femur", "kind": "offset", "offset_deg": 8}])
    assert 5 < error_deg(offset) - error_deg(intact) < 8.5  # in stance the floor pushes back on the foot
    move(intact, 0, 1, +30), move(offset, 0, 1, +30)  # the leg in the air: nothing pushes back
    assert error_deg(offset) - error_deg(intact) == pytest.approx(8.0, abs=0.3)  # beyond the intact servo's own sag


def test_a_missing_leg_has_no_tibia_no_foot_and_no_contacts():
    robot = standing([{"leg": "R3", "kind": "missing"}])
    m = robot.model
    tibia = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "spider/R3_tibia")
    assert not np.any(m.geom_bodyid == tibia)  # the tibia capsule and foot are gone
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "spider/foot_R3") == -1 and robot.ids.foot_geom[6] == -1
    assert m.body_mass[tibia] == pytest.approx(HORN_MASS_KG)
    intact_mass = SimRobot(world=None, lidar=False).model.body_subtreemass[robot.ids.body]
    assert intact_mass - m.body_subtreemass[robot.ids.body] == pytest.approx(DESC.tibia_mass_kg - HORN_MASS_KG)
    contacts = np.zeros(8, dtype=bool)
    for _ in range(100):
        robot.sleep_until(robot.now() + 0.02)
        contacts |= robot.foot_contacts()
        geoms = robot.data.contact.geom[: robot.data.ncon]
        assert not np.isin(geoms, np.flatnonzero(m.geom_bodyid == tibia)).any()
    assert contacts.tolist() == [True] * 6 + [False, True]
    assert robot.body_height() > 0.09  # seven legs stand


def test_a_friction_fault_sets_that_foots_sliding_friction_in_its_contacts():
    robot = standing([{"leg": "L4", "kind": "friction", "sliding": 0.3}])
    c, feet = robot.data.contact, robot.ids.foot_geom
    seen = {}
    for i in range(robot.data.ncon):
        for leg, g in enumerate(feet):
            if g in c.geom[i]:
                seen[LEGS[leg]] = float(c.friction[i][0])
    assert seen["L4"] == pytest.approx(0.3)
    assert all(v == pytest.approx(DESC.foot_friction[0]) for k, v in seen.items() if k != "L4") and len(seen) == 8


def test_a_low_friction_foot_slides_where_the_intact_foot_holds():
    """Swing the L4 coxa with its foot down, at 30 % torque (about 3.7 N at the foot, below the ~4 N of
    static friction a rubber foot has under an eighth of the body): a worn foot slides, the intact one holds."""
    def foot_slip_mm(faults):
        robot = standing([{"servo": "L4.coxa", "kind": "weak", "torque_fraction": 0.3}, *faults])
        before = robot.foot_sites()[3, :2].copy()
        move(robot, 3, 0, +30, duration_s=0.6)
        return 1000 * float(np.hypot(*(robot.foot_sites()[3, :2] - before)))

    intact, worn = foot_slip_mm([]), foot_slip_mm([{"leg": "L4", "kind": "friction", "sliding": 0.05}])
    assert worn > intact + 20, (worn, intact)


# -- switched on mid-run ---------------------------------------------------------------------------
MODEL_FIELDS = ("actuator_biasprm", "actuator_ctrlrange", "actuator_forcerange", "actuator_dynprm", "geom_friction")


@pytest.mark.parametrize("entry", [f for f in ISSUE_FAULTS if f["kind"] != "missing"], ids=lambda f: f["kind"])
def test_a_fault_switched_on_mid_run_is_the_fault_built_from_the_description(entry):
    built = SimRobot(world=None, lidar=False, description=DESC.with_faults([entry]))
    robot = standing()
    robot.inject_fault(entry)
    for name in MODEL_FIELDS:
        np.testing.assert_allclose(getattr(robot.model, name), getattr(built.model, name), atol=1e-12, err_msg=name)
    assert [str(f) for f in robot.faults] == [str(built.description.faults[0])]


def test_a_limp_or_stuck_servo_switched_on_mid_run_stops_following():
    robot = standing()
    robot.inject_fault({"servo": "L2.femur", "kind": "limp"})
    assert abs(move(robot, 1, 1, +40)["moved_deg"]) < 3
    robot = standing()
    robot.inject_fault(Fault(kind="stuck", leg="L2", joint="tibia", value=-60.0))
    robot.sleep_until(robot.now() + 1.0)
    assert move(robot, 1, 2, -40)["at_deg"] == pytest.approx(-60, abs=0.5)


def test_a_leg_lost_mid_run_loses_its_contacts_and_mass_and_reset_brings_it_back():
    robot = standing()
    intact_mass = float(robot.model.body_subtreemass[robot.ids.body])
    assert robot.foot_contacts()[6]
    robot.inject_fault({"leg": "R3", "kind": "missing"})
    robot.sleep_until(robot.now() + 1.0)
    assert not robot.foot_contacts()[6] and robot.foot_contacts().sum() == 7
    assert intact_mass - robot.model.body_subtreemass[robot.ids.body] == pytest.approx(DESC.tibia_mass_kg - HORN_MASS_KG)
    robot.reset()
    assert robot.faults == () and robot.model.body_subtreemass[robot.ids.body] == pytest.approx(intact_mass)
    robot.set_servo_power(True)
    robot.sleep_until(1.0)
    assert robot.foot_contacts().all()


def test_a_second_fault_on_a_faulty_servo_is_refused_and_changes_nothing():
    robot = standing([{"servo": "L2.femur", "kind": "limp"}])
    before = robot.model.actuator_biasprm.copy()
    with pytest.raises(ConfigError, match=r"faults\[0\] \{servo: L2.femur, kind: offset, offset_deg: 5\}: L2.femur already has a fault \(already acting\)"):
        robot.inject_fault({"servo": "L2.femur", "kind": "offset", "offset_deg": 5})
    with pytest.raises(ConfigError, match="unknown kind 'broken'"):
        robot.inject_fault({"servo": "L3.femur", "kind": "broken"})
    t = robot.now()
    with pytest.raises(ConfigError, match=r"faults\[1\] \{leg: L0, kind: missing\}: unknown leg 'L0'"):
        robot.reset(faults=[{"servo": "L3.femur", "kind": "limp"}, {"leg": "L0", "kind": "missing"}])
    np.testing.assert_array_equal(robot.model.actuator_biasprm, before)
    assert len(robot.faults) == 1 and robot.now() == t


def test_reset_with_faults_starts_stuck_joints_at_their_angle():
    robot = SimRobot(world=None, lidar=False)
    robot.reset(faults=[{"servo": "L3.tibia", "kind": "stuck", "at_deg": -40}])
    assert robot.joint_positions()[2, 2] == pytest.approx(np.deg2rad(-40))
    assert [str(f) for f in robot.faults] == ["L3.tibia stuck at_deg=-40"]
    robot.reset()
    np.testing.assert_allclose(robot.joint_positions(), Q0, atol=1e-12)


# -- the real backend refuses -------------------------------------------------------------------
def test_the_real_backend_refuses_a_description_with_faults_before_touching_the_bus(tmp_path):
    desc = load_description(write_description(tmp_path / "damaged.yaml", [{"servo": "L2.femur", "kind": "limp"}]))
    bus = FakeI2CBus()
    with pytest.raises(ConfigError) as err:
        RealRobot(description=desc, i2c=bus, lidar_port=None)
    assert str(err.value) == f"{REFUSAL} ({tmp_path / 'damaged.yaml'})"
    assert bus.led_writes() == []


def test_spider_run_on_the_real_backend_refuses_a_damaged_description_in_one_line(tmp_path):
    damaged = write_description(tmp_path / "damaged.yaml", [{"leg": "R3", "kind": "missing"}])
    commands = tmp_path / "walk.txt"
    commands.write_text("0 power_on\n1 forward 0.1\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT), BLINKA_SKIP_DEPENDENCY_CHECK="1")
    done = subprocess.run([sys.executable, "-m", "tests.fakes.real_backend_cli", str(tmp_path / "bus.json"), "run", "--backend", "real",
                           "--no-lidar", "--description", str(damaged), "--commands", str(commands), "--duration", "1",
                           "--out", str(tmp_path / "out"), "--quiet"],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.strip().splitlines() == [f"spider run: error: {REFUSAL} ({damaged})"]
    assert all(ticks is None for ticks in json.loads((tmp_path / "bus.json").read_text()).values())  # no servo ever pulsed


# -- envs and the dm task -------------------------------------------------------------------------
def test_walk_env_with_faults_resets_and_steps_a_damaged_twin():
    env = gym.make("spider/Walk-v0", faults=[{"leg": "R3", "kind": "missing"}, {"servo": "L2.femur", "kind": "limp"}])
    _, info = env.reset(seed=0)
    assert info["faults"] == ("R3 missing", "L2.femur limp")
    contacts = np.zeros(8)
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(env.unwrapped.neutral_action)
        contacts += obs[env.unwrapped.observation_slices()["foot_contacts"]]
        assert np.isfinite(obs).all() and np.isfinite(reward) and not terminated
    assert contacts[6] == 0 and contacts[[0, 1, 2, 3, 4, 5, 7]].min() >= 90  # the reset noise lifts a foot for a step or two
    assert np.all(env.unwrapped.robot.actuator_torques()[1, 1] == 0.0)
    env.close()


def test_gait_tune_env_draws_its_faults_from_a_sampler_at_each_reset():
    def one_leg_lost(rng):
        return [{"leg": LEGS[int(rng.integers(8))], "kind": "missing"}]

    env = gym.make("spider/GaitTune-v0", faults=one_leg_lost)
    drawn = []
    for seed in range(6):
        _, info = env.reset(seed=seed)
        (fault,) = info["faults"]
        leg = LEGS.index(fault.split()[0])
        for _ in range(60):
            obs, _, terminated, _, _ = env.step(np.zeros(env.action_space.shape))
        assert not env.unwrapped.robot.foot_contacts()[leg] and np.isfinite(obs).all() and not terminated
        drawn.append(fault)
    assert len(set(drawn)) > 1  # a different leg in different episodes
    assert env.reset(seed=3)[1]["faults"] == (drawn[3],)  # seeded by reset(seed=)
    env.close()


def test_an_env_with_a_bad_fault_list_fails_at_make_with_a_config_error():
    with pytest.raises(ConfigError, match=r"faults\[0\] \{leg: L9, kind: missing\}: unknown leg 'L9'"):
        gym.make("spider/Walk-v0", faults=[{"leg": "L9", "kind": "missing"}])
    env = gym.make("spider/Walk-v0", faults=lambda rng: [{"servo": "L1.femur", "kind": "weak", "torque_fraction": 2}])
    with pytest.raises(ConfigError, match="the faults sampler returned a bad list: .*torque_fraction 2 is out of range"):
        env.reset(seed=0)


def test_the_dm_walk_task_takes_a_fault_list_and_a_sampler():
    from spider_sim.dm import load

    env = load("walk", random_state=0, faults=[{"leg": "R3", "kind": "missing"}, {"servo": "L2.tibia", "kind": "stuck", "at_deg": -60}])
    env.reset()
    walker = env.task.walker
    action = walker.q_neutral.ravel().copy()
    action[5] = np.deg2rad(-120)  # L2 tibia told elsewhere
    for _ in range(50):
        ts = env.step(action)
    assert ts.observation["spider/foot_contacts"][6] == 0.0 and len(walker.ground_contact_geoms) == 7
    assert np.rad2deg(env.physics.bind(walker.observable_joints[5]).qpos[0]) == pytest.approx(-60, abs=0.5)

    env = load("walk", random_state=1, faults=lambda rng: [{"leg": LEGS[int(rng.integers(8))], "kind": "missing"}])
    for _ in range(3):
        env.reset()
        walker = env.task.walker
        for _ in range(25):
            ts = env.step(walker.q_neutral.ravel())
        (fault,) = walker.faults
        contacts = ts.observation["spider/foot_contacts"]
        assert contacts[fault.leg_index] == 0.0 and contacts.sum() == 7


# -- the CLI end to end ---------------------------------------------------------------------------
def test_spider_run_walks_a_damaged_twin_end_to_end(tmp_path):
    damaged = write_description(tmp_path / "damaged.yaml", ISSUE_FAULTS)
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-m", "spider.cli.main", "run", "--description", str(damaged), "--duration", "5",
                           "--out", str(tmp_path / "out"), "--quiet"], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["sim_s"] == pytest.approx(5.0) and metrics["falls"] == 0 and metrics["distance_m"] > 0.2


def test_spider_serve_serves_a_damaged_twin_to_a_station_with_the_nominal_description(tmp_path):
    from spider.link.keys import load_key
    from spider.session.backends import open_robot

    key_file = tmp_path / "link.key"
    load_key(key_file)
    damaged = write_description(tmp_path / "damaged.yaml", [{"leg": "R3", "kind": "missing"}])
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT), BLINKA_SKIP_DEPENDENCY_CHECK="1")
    proc = subprocess.Popen([sys.executable, "-m", "spider.cli.main", "serve", "--backend", "sim", "--bind", "127.0.0.1:0",
                             "--description", str(damaged), "--key", str(key_file), "--duration", "60"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        assert "sim robot in world room on udp://127.0.0.1:" in line, line + proc.stderr.read()
        url = next(w for w in line.split() if w.startswith("udp://"))
        station = open_robot(url, key_file=str(key_file), connect_timeout_s=20.0)  # the fingerprint leaves faults out
        try:
            gait = GaitEngine(DESC.geometry(), DESC.gait_params())
            power_on(station, gait, 0.02)
            start = np.asarray(station.status()["truth"], dtype=float)
            drive(station, gait, lambda t: forward(), 4.0, 0.02)
            end, status = np.asarray(station.status()["truth"], dtype=float), station.status()
        finally:
            station.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 143 and "stopped" in err and "Traceback" not in err, err
    assert status["link_ok"] and status["trips"] == {}
    assert np.hypot(*(end[:2] - start[:2])) > 0.15  # the seven-legged twin walks for the station


def test_a_leg_lost_mid_run_keeps_the_robot_where_it_is():
    """Switching a missing leg on recomputes the model's masses (mj_setConst), which by itself puts the
    state at qpos0: the robot would jump back to its start. The state is kept around it."""
    from spider_sim.robot import SimRobot

    robot = SimRobot(world="room", seed=0, lidar=False)
    robot.sleep_until(0.5)
    qpos, qvel = robot.data.qpos.copy(), robot.data.qvel.copy()
    robot.inject_fault(parse_faults([{"leg": "R3", "kind": "missing"}])[0])
    np.testing.assert_array_equal(robot.data.qpos, qpos)
    np.testing.assert_array_equal(robot.data.qvel, qvel)
    robot.close()
