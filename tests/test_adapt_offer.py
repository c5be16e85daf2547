"""The diagnosis offers "walk without L3" and `--adapt` takes it: the loop folds the leg, the robot walks straight again."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from spider.paths import DEFAULT_DESCRIPTION
from spider.session.options import RunOptions
from spider.session.session import build, collect
from spider.twin.offer import offer

ENV = dict(os.environ, MUJOCO_GL="egl", BLINKA_SKIP_DEPENDENCY_CHECK="1")
RUN_S = 30.0
SETTLE_S = 3.0  # after the offer is taken: the gait stops, folds the leg and walks on


# -- the offer ------------------------------------------------------------------------------------
def test_a_fault_of_one_leg_offers_to_walk_without_it():
    assert offer([("L3.femur limp", 0.82), ("L3 missing", 0.11), ("R1.coxa stuck", 0.07)]) == {
        "action": "walk without L3", "command": "leg_lost L3", "leg": "L3", "p": 0.93}
    assert offer([{"fault": "R2 missing", "p": 0.6}, {"fault": "nominal", "p": 0.4}])["leg"] == "R2"
    # the leg's belief is summed over its hypotheses: no single one needs a majority
    assert offer([("L1.tibia stuck", 0.3), ("L1.femur limp", 0.25), ("nominal", 0.45)])["p"] == 0.55


@pytest.mark.parametrize("ranked", [
    [("obstacle front", 0.9), ("L3.femur limp", 0.1)],  # a collision is the navigator's, not the gait's
    [("left feet slip", 0.7), ("L2 missing", 0.3)],
    [("nominal", 0.95), ("L4.coxa limp", 0.05)],
    [("L3.femur limp", 0.4), ("R1.coxa stuck", 0.35), ("nominal", 0.25)],  # the leg is not more likely than the rest
    [],
])
def test_no_offer_without_a_likely_leg_fault(ranked):
    assert offer(ranked) is None


# -- --adapt in a sim run -------------------------------------------------------------------------
def damaged_description(tmp_path):
    raw = yaml.safe_load(DEFAULT_DESCRIPTION.read_text())
    raw["faults"] = [{"servo": "L3.femur", "kind": "limp"}]
    path = tmp_path / "limp_l3.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


class AdaptedSeen:
    """An observer of the stream: what each snapshot's status says was adapted."""

    def __init__(self, seen):
        self.seen = seen

    def publish(self, snap):
        self.seen.append(snap.status.get("adapted"))

    def close(self):
        pass


def walk(tmp_path, adapt):
    """`spider run --description limp_l3.yaml --shadow [--adapt]` in the office, walking straight at 0.2 m/s, with truth probes."""
    commands = tmp_path / "forward.txt"
    commands.write_text("0 forward 0.2\n")
    session = build(RunOptions(backend="sim", world="office", description=damaged_description(tmp_path), commands=commands,
                               duration_s=RUN_S, progress=False, shadow=True, adapt=adapt, out=tmp_path / f"run_{adapt}",
                               record=tmp_path / f"run_{adapt}.mcap"))
    probes, twin_seen = [], []
    l3 = session.robot.description.leg_names.index("L3")

    def probe(loop):
        robot = loop.robot
        probes.append((robot.now(), *robot.true_pose(), float(robot.foot_sites()[l3, 2])))

    for k in range(int(RUN_S / 0.1)):
        session.loop.at(k * 0.1, probe)
    session.stream.attach(AdaptedSeen(twin_seen))
    record = session.run()
    metrics, _ = collect(session, record)
    return metrics["twin"], np.array(probes), twin_seen, session.robot.description.foot_radius_m


def twin_messages(path):
    """The decoded spider_msgs/TwinStatus messages of a recording's /spider/twin."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        return [m.decoded_message for m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=["/spider/twin"])]


def drift_deg_per_m(probes, t0):
    after = probes[probes[:, 0] >= t0]
    heading = np.unwrap(after[:, 3])
    return abs(math.degrees(heading[-1] - heading[0])) / float(np.hypot(*(after[-1, 1:3] - after[0, 1:3])))


def test_adapt_takes_the_offer_the_leg_stays_up_and_the_robot_walks_straight(tmp_path):
    adapted, probes, seen, foot_radius = walk(tmp_path, adapt=True)
    assert adapted["alarms"] and adapted["alarms"][0]["kind"] == "damage", adapted["alarms"]
    first = adapted["diagnosis"][0]
    assert first["ranked"][0]["fault"].startswith("L3"), first["ranked"][:3]
    assert first["offer"]["action"] == "walk without L3"
    (taken,) = adapted["adapted"]
    assert taken["action"] == "walk without L3" and taken["leg"] == "L3" and taken["diagnosis_t_s"] == first["t_s"]
    assert any(s and s[0]["action"] == "walk without L3" for s in seen)  # on the stream too
    offers = [(m.offer, m.offer_leg, m.offer_p, m.offer_taken) for m in twin_messages(tmp_path / "run_True.mcap")]
    assert ("walk without L3", "L3") in {o[:2] for o in offers}  # and in the recording's /spider/twin
    assert [o for o in offers if o[3]] and all(o[1] == "L3" and o[2] >= 0.5 for o in offers if o[3])
    t_fold = taken["t_s"] + SETTLE_S
    assert probes[probes[:, 0] >= t_fold, 4].min() > foot_radius + 0.02, "the folded L3 foot came down"
    # walking on seven legs is what the shadow predicts too: no alarm once a window has passed since the fold
    assert not [a for a in adapted["alarms"] if a["t_s"] > t_fold + 5.0], adapted["alarms"]

    plain, probes_plain, _, _ = walk(tmp_path, adapt=False)
    assert plain["diagnosis"][0]["offer"]["leg"] == "L3" and plain["adapted"] == []  # offered, not taken
    assert not [m for m in twin_messages(tmp_path / "run_False.mcap") if m.offer_taken]
    assert probes_plain[probes_plain[:, 0] >= t_fold, 4].min() < foot_radius + 0.005  # the limp leg walks on the floor
    with_adapt, without = drift_deg_per_m(probes, t_fold), drift_deg_per_m(probes_plain, t_fold)
    assert with_adapt < 0.25 * without, (with_adapt, without)
    assert with_adapt < 2.0


def test_adapt_without_the_shadow_is_one_clean_error(tmp_path):
    run = subprocess.run([sys.executable, "-m", "spider.cli.main", "run", "--adapt", "--duration", "1", "--quiet",
                          "--out", str(tmp_path / "out")], capture_output=True, text=True, env=ENV, timeout=120)
    assert run.returncode == 2
    assert run.stderr.splitlines()[0] == "spider run: error: --adapt needs the shadow twin (--shadow; it is off by default in the sim)"
    assert not (tmp_path / "out").exists()
