"""`spider adapt`: Intelligent Trial and Error's pieces, and an adaptation of a damaged twin that really walks faster."""

import json
import os
import shutil

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from spider.adaptation.gp import posterior
from spider.adaptation.ite import Adaptation, Candidate
from spider.adaptation.map_elites import Archive, save_archive
from spider.adaptation.ite import TRIM_GAIN_DEG_PER_M
from spider.adaptation.specs import drag_notes, dragging_of, lost_legs_of
from spider.cli.main import main
from spider.errors import ConfigError
from spider.paths import DEFAULT_DESCRIPTION
from spider.robot.description import load_description
from spider.session.adapt_trial import measure
from spider_sim.envs.gait_eval import evaluate_gait_settings

DAMAGE = [{"leg": "L1", "kind": "missing"}, {"leg": "L3", "kind": "missing"}]  # one tetrapod group loses half its legs


def _candidates(priors):
    return [Candidate({"pattern": "tetrapod"}, np.full(8, 0.1 + 0.8 * k / max(len(priors) - 1, 1)), p, f"c{k}")
            for k, p in enumerate(priors)]


def test_the_posterior_is_the_prior_until_a_trial_then_follows_it():
    x = np.array([[0.1] * 8, [0.15] * 8, [0.9] * 8])
    prior = np.array([0.2, 0.19, 0.1])
    mu, sd = posterior(x, prior, np.zeros((0, 8)), np.zeros(0), np.zeros(0))
    np.testing.assert_array_equal(mu, prior)
    np.testing.assert_allclose(sd, 0.1)
    mu, sd = posterior(x, prior, x[:1], np.array([0.05]), prior[:1])
    assert mu[0] == pytest.approx(0.05, abs=0.005) and sd[0] < 0.02  # measured there
    assert mu[1] < 0.1 and mu[2] == pytest.approx(0.1, abs=0.01)  # the neighbour learns, the far one hardly


def test_ite_tries_the_best_prediction_learns_and_stops_at_alpha():
    a = Adaptation(_candidates([0.1, 0.2, 0.05]), alpha=0.9)
    assert a.propose() == 1
    a.tell(1, 0.02, 0.02, 0.0, 10.0)  # the favourite disappoints on the damaged robot
    nxt = a.propose()
    assert nxt in (0, 2) and not a.done
    a.tell(nxt, 0.2, 0.2, 0.0, 10.0)
    assert a.done and "0.9" in a.reason and a.best.index == nxt and a.propose() is None


def test_stop_always_wins_and_the_budget_and_trial_limits_hold():
    a = Adaptation(_candidates([0.2, 0.1]))
    a.stop()
    assert a.done and a.propose() is None and a.reason == "stopped by a person"
    b = Adaptation(_candidates([0.3, 0.3, 0.3, 0.3]), budget_s=25.0, alpha=1.0)
    while (k := b.propose()) is not None:
        b.tell(k, 0.01, 0.01, 0.0, 10.0)
    assert "budget" in b.reason and len(b.trials) == 2 and b.robot_s <= 25.0  # a third 10 s trial would overrun it
    c = Adaptation(_candidates([0.3] * 5), max_trials=2, alpha=1.0)
    c.tell(c.propose(), 0.0, 0.0, 0.0, 1.0), c.tell(c.propose(), 0.0, 0.0, 0.0, 1.0)
    assert c.done and "2 trials" in c.reason


def test_a_seeded_candidate_goes_first_and_diagnosis_labels_name_legs():
    a = Adaptation(_candidates([0.2, 0.1, 0.0]), first=2)
    assert a.propose() == 2
    assert lost_legs_of(["L3 missing", "R2.femur limp", "L4.coxa weak torque_fraction=0.3"]) == ("L3", "R2")
    with pytest.raises(ConfigError, match="unknown leg 'X3'"):
        lost_legs_of(["X3 missing"])


def test_the_trial_measure_is_speed_along_the_start_heading_with_the_turn_penalty():
    t = np.linspace(0, 4, 41)
    poses = np.stack([0.1 * t, np.zeros_like(t), 0.05 * t], axis=1)
    m = measure(t, poses, 1.0, 3.0)
    assert m["speed_mps"] == pytest.approx(0.1 * np.cos(0.05), rel=1e-6) and m["turn_rad"] == pytest.approx(0.1)
    assert m["performance"] == pytest.approx(m["speed_mps"] - 2.0 * 0.1 / 2.0)
    assert m["drift_deg_per_m"] == pytest.approx(np.degrees(0.1) / (0.2 * np.cos(0.05)), rel=1e-6)
    from spider_sim.envs.gait_eval import walk_performance  # the repertoire scores its twin walks the same way

    assert walk_performance(0.2 * 2.0, 0.1, 2.0, False) == pytest.approx(0.2 - 2.0 * 0.1 / 2.0)


def test_a_fast_drifting_trial_is_trimmed_from_its_measured_drift_and_only_a_straight_one_stops_it():
    a = Adaptation(_candidates([0.2, 0.1, 0.05]), alpha=0.9)
    k = a.propose()
    a.tell(k, 0.19, 0.2, 0.05, 10.0, drift_deg_per_m=5.0)  # fast enough to stop on, but it turns 5 deg/m
    assert not a.done and a.propose() == k  # the same candidate again, trimmed
    trim = a.gait_of(k)["heading_trim"]
    assert trim == pytest.approx(-5.0 / TRIM_GAIN_DEG_PER_M, abs=1e-4) and a.gait_of(k)["pattern"] == "tetrapod"
    a.tell(k, 0.19, 0.2, 0.01, 10.0, drift_deg_per_m=2.0)  # better, not yet straight: the secant gain sets the next
    secant = (2.0 - 5.0) / trim
    assert a.propose() == k and a.gait_of(k)["heading_trim"] == pytest.approx(trim - 2.0 / secant, abs=1e-4)
    a.tell(k, 0.195, 0.195, 0.0, 10.0, drift_deg_per_m=0.3)
    assert a.done and "+0.30 deg/m" in a.reason
    assert a.best_gait == {"pattern": "tetrapod", "heading_trim": a.best.heading_trim} and a.best.drift_deg_per_m == 0.3
    assert [t.performance for t in a.trials][0] == pytest.approx(0.19 - 0.02 * (5.0 - 1.0))  # the score counts the drift


def test_the_heading_trim_turns_the_twin_and_the_adaptation_trims_a_measured_drift_away():
    """R1 + R2 missing, the intact tetrapod turns right; the adaptation's trims (nominal gain, then secant) straighten it."""
    faults = [{"leg": "R1", "kind": "missing"}, {"leg": "R2", "kind": "missing"}]
    left = evaluate_gait_settings({"heading_trim": 0.05}, duration_s=3.0)
    right = evaluate_gait_settings({"heading_trim": -0.05}, duration_s=3.0)
    assert left["drift_deg_per_m"] > 4.0 and right["drift_deg_per_m"] < -4.0
    a = Adaptation([Candidate({}, np.full(8, 0.5), 0.2, "tetrapod")], max_trials=4)
    walks = []
    while (k := a.propose()) is not None:
        r = evaluate_gait_settings(a.gait_of(k), faults=faults, duration_s=4.0)
        walks.append(r)
        a.tell(k, r["performance"], r["speed_mps"], r["turn_rad"], 4.0, drift_deg_per_m=r["drift_deg_per_m"])
    assert walks[0]["drift_deg_per_m"] < -3.0 and 2 <= len(walks) <= 4
    assert abs(walks[-1]["drift_deg_per_m"]) <= 1.0 and walks[-1]["speed_mps"] > 0.9 * walks[0]["speed_mps"], walks
    assert a.best_gait["heading_trim"] > 0.0  # a right turn is trimmed with a left one


def test_a_limp_femur_means_the_leg_drags_and_is_said_so():
    labels = ["L2.femur limp", "R3 missing", "L4.tibia limp", "R1.femur stuck at_deg=-30"]
    assert lost_legs_of(labels) == ("L2", "R3", "L4", "R1")
    assert dragging_of(labels) == {"L2": "femur limp", "R1": "femur stuck"}  # a limp tibia still folds: the femur lifts it
    assert drag_notes(dragging_of(labels)) == ["L2 drags: femur limp, cannot be lifted", "R1 drags: femur stuck, cannot be lifted"]


@pytest.fixture(scope="module")
def small_repertoire(tmp_path_factory):
    """A real small repertoire of the intact robot: its own patterns and random custom gaits, walked in the twin."""
    from spider.session.repertoire import RepertoireConfig, evaluate_batch, seed_genomes

    desc = load_description()
    cfg = RepertoireConfig(duration_s=1.5, warmup_s=0.5)
    rng = np.random.default_rng(1)
    genomes = np.concatenate([seed_genomes(desc), rng.random((12, 45))])
    archive = Archive(genome_size=45)
    for g, r in zip(genomes, evaluate_batch(genomes, cfg, desc)):
        archive.add(g, np.asarray(r["contact"]), r["performance"])
    out = tmp_path_factory.mktemp("repertoire")
    save_archive(archive, out / "archive.npz")
    assert len(archive) >= 3
    return out


def test_adapt_on_a_damaged_twin_writes_a_gait_that_walks_faster_than_the_intact_gait(small_repertoire, tmp_path):
    damaged = tmp_path / "damaged.yaml"
    shutil.copy(DEFAULT_DESCRIPTION, damaged)
    with damaged.open("a") as f:
        f.write("\nfaults:\n" + "".join(f"  - {{leg: {d['leg']}, kind: missing}}\n" for d in DAMAGE))
    out = tmp_path / "adapt"
    argv = ["adapt", "--backend", "sim", "--description", str(damaged), "--budget-s", "30", "--walk-s", "3",
            "--repertoire", str(small_repertoire), "--out", str(out)]
    assert main(argv) == 0
    summary = json.loads((out / "adapt.json").read_text())
    assert summary["trials"] > 0, summary  # it walked at least one trial
    assert summary["trials"] <= 15 and summary["robot_s"] <= 30, summary  # within --max-trials' default and --budget-s
    adapted = load_description(out / "description.yaml")  # what `spider run --description` loads
    assert adapted.faults == load_description(damaged).faults
    adapted.gait_params()
    # measured here on the twin's ground truth (adapt itself only saw SLAM): 8 s forward on the damaged robot
    mine = evaluate_gait_settings({}, description=adapted, duration_s=8.0, warmup_s=1.0)
    intact = evaluate_gait_settings({}, description=load_description(damaged), duration_s=8.0, warmup_s=1.0)
    assert not mine["fell"]
    assert mine["speed_mps"] > intact["speed_mps"] + 0.01, (mine, intact)


def test_bad_adapt_input_is_one_clean_line(tmp_path, capsys):
    assert main(["adapt", "--out", str(tmp_path / "a"), "--repertoire", str(tmp_path / "none")]) == 2
    assert capsys.readouterr().err.splitlines()[0] == (f"spider adapt: error: --repertoire {tmp_path / 'none'}: no archive.npz "
                                                       "there (build one with `spider repertoire --out DIR`)")
    assert main(["adapt", "--out", str(tmp_path / "a"), "--seed-diagnosis", "L9 missing"]) == 2
    assert capsys.readouterr().err.splitlines()[0] == ("spider adapt: error: --seed-diagnosis 'L9 missing': unknown leg 'L9'; "
                                                       "legs are L1 L2 L3 L4 R1 R2 R3 R4")
