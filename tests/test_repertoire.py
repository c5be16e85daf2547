"""`spider repertoire`: the custom gait pattern, MAP-Elites' archive, and a real run on a local Ray that checkpoints and resumes."""

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # a single-node Ray on loopback only (before ray loads)

import numpy as np
import pytest
import yaml

if os.environ.get("CI"):  # CI installs the [scale] extra: there a missing one fails, it does not skip
    import matplotlib  # noqa: F401
    import ray
else:
    ray = pytest.importorskip("ray", reason="the [scale] extra (ray[tune], matplotlib) is not installed")
    pytest.importorskip("matplotlib", reason="the [scale] extra (ray[tune], matplotlib) is not installed")

from gait import commands as cmd  # noqa: E402
from gait.engine import GaitEngine  # noqa: E402
from gait.params import gait_params_from, merge_gait_settings  # noqa: E402
from gait.repertoire_params import SIZE, decode, encode_pattern  # noqa: E402
from spider.adaptation.map_elites import N_CELLS, Archive, cell_of, load_archive, save_archive  # noqa: E402
from spider.cli.main import main  # noqa: E402
from spider.robot.description import load_description  # noqa: E402
from spider.session.repertoire import RepertoireConfig, run_repertoire  # noqa: E402
from spider_sim.envs.gait_eval import evaluate_gait_settings  # noqa: E402

DESC = load_description()


def _params(gait):
    return gait_params_from(merge_gait_settings(DESC.gait_defaults, gait), DESC.stance_foot_radius_m,
                            DESC.stance_body_height_m, DESC.foot_radius_m)


def _walk(params, ticks=150):
    engine = GaitEngine(DESC.geometry(), params)
    qs = [engine.step(cmd.Walk(0.2) if k == 0 else None, 0.02) for k in range(ticks)]
    return engine, np.array(qs)


def test_the_custom_pattern_at_the_tetrapods_settings_walks_exactly_the_tetrapod():
    tetra = _params({})
    genome = encode_pattern("tetrapod", *tetra.cycle("tetrapod"), tetra.step_height_m, tetra.body_height_m)
    custom = _params(decode(genome))
    assert custom.pattern == "custom" and custom.custom is not None
    (e1, q1), (e2, q2) = _walk(tetra), _walk(custom)
    assert e2.mode == "walk" and e2.pattern_name == "custom"
    np.testing.assert_allclose(q2, q1, atol=1e-9)


def test_per_leg_settings_change_the_custom_gait():
    base = decode(encode_pattern("tetrapod", 0.8, 0.5, 0.04, 0.11))
    longer = {**base, "custom": {**base["custom"], "stride_scale": [1.3] * 4 + [0.7] * 4, "duty": [0.6] * 8}}
    e1, q1 = _walk(_params(base))
    e2, q2 = _walk(_params(longer))
    assert e2.duty == pytest.approx(0.6) and e1.duty == pytest.approx(0.5)
    assert np.abs(q2 - q1).max() > 0.05  # the strides differ from the tetrapod's


@pytest.mark.parametrize("bad, needle", [
    ({"pattern": "custom"}, "needs a 'custom:' mapping"),
    ({"pattern": "custom", "custom": {"duty": [0.5] * 7}}, "custom.duty' must be a list of 8"),
    ({"pattern": "custom", "custom": {"duty": [1.5] * 8}}, "custom.duty' entries must be numbers in [0.05, 0.95]"),
    ({"pattern": "custom", "custom": {"speed": 1}}, "unknown gait setting(s) custom.speed"),
])
def test_bad_custom_settings_raise_naming_the_key(bad, needle):
    with pytest.raises(ValueError) as info:
        gait_params_from(bad, 0.15, 0.11, 0.012)
    assert needle in str(info.value)


def test_the_archive_keeps_the_best_per_cell_and_round_trips(tmp_path):
    a = Archive(genome_size=SIZE)
    d = np.full(8, 0.55)
    assert a.add(np.zeros(SIZE), d, 0.1) and not a.add(np.ones(SIZE), d + 0.01, 0.05) and a.add(np.ones(SIZE), d, 0.2)
    assert not a.add(np.ones(SIZE), np.full(8, 0.1), float("-inf"))  # a fall never enters
    assert len(a) == 1 and a.evaluations == 4 and a.best()[2] == 0.2
    assert cell_of(np.zeros(8)) == 0 and cell_of(np.ones(8)) == N_CELLS - 1 == 5**8 - 1
    save_archive(a, tmp_path / "a.npz", wall_s=1.5)
    b, extra = load_archive(tmp_path / "a.npz")
    assert b.elites.keys() == a.elites.keys() and b.evaluations == 4 and float(extra["wall_s"]) == 1.5
    np.testing.assert_array_equal(b.arrays()["genomes"], a.arrays()["genomes"])


def test_one_evaluation_measures_the_tetrapod_and_a_missing_legs_contacts():
    r = evaluate_gait_settings({}, duration_s=1.5, warmup_s=0.5)
    assert not r["fell"] and 0.15 < r["speed_mps"] < 0.25 and abs(r["turn_rad"]) < 0.05
    assert all(0.4 < c < 0.8 for c in r["contact"])  # a tetrapod: each foot down about half the time
    hurt = evaluate_gait_settings({}, faults=[{"leg": "L3", "kind": "missing"}], duration_s=1.5, warmup_s=0.5)
    assert hurt["contact"][2] == 0.0 and min(hurt["contact"][:2] + hurt["contact"][3:]) > 0.3


@pytest.fixture(scope="module")
def local_ray():
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_a_repertoire_on_local_ray_fills_cells_checkpoints_and_resumes(local_ray, tmp_path):
    out = tmp_path / "rep"
    argv = ["repertoire", "--out", str(out), "--evaluations", "120", "--initial", "40", "--checkpoint-every", "50",
            "--duration-s", "1.0", "--warmup-s", "0.5", "--no-progress"]
    assert main(argv) == 0
    first, _ = load_archive(out / "archive.npz")
    assert first.evaluations == 120 and len(first) >= 40  # different gaits land in different cells
    assert first.best()[2] > 0.1  # the seeded tetrapod walks
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cells_filled"] == len(first) and summary["evaluations"] == 120 and summary["workers"] == 2
    from PIL import Image

    assert Image.open(out / "map.png").size[0] > 300
    best = yaml.safe_load((out / "best_gait.yaml").read_text())["gait"]
    assert _params(best).pattern == "custom"  # the best elite is a gait section the description takes

    seen = []
    cfg = RepertoireConfig(evaluations=240, initial=40, checkpoint_every=40, duration_s=1.0, warmup_s=0.5)
    resumed, numbers = run_repertoire(cfg, out, resume=True, progress=False,
                                      on_checkpoint=lambda a: seen.append(load_archive(out / "archive.npz")[0]))
    assert resumed.evaluations == 240 and seen and seen[0].evaluations >= 160  # checkpoints written on the way
    assert set(first.elites) <= set(resumed.elites) and len(resumed) > len(first)
    for cell, row in first.elites.items():  # an elite is only ever replaced by a better one
        assert resumed.performance[resumed.elites[cell]] >= first.performance[row]
    assert numbers["wall_s"] > float(summary["wall_s"])  # the resumed run's time adds to the checkpoint's


def test_bad_repertoire_input_is_one_clean_line(tmp_path, capsys):
    assert main(["repertoire", "--out", str(tmp_path / "r"), "--resume", "--evaluations", "5"]) == 2
    assert capsys.readouterr().err.splitlines()[0] == f"spider repertoire: error: --resume: no checkpoint {tmp_path / 'r' / 'archive.npz'}"
    assert main(["repertoire", "--out", str(tmp_path / "r"), "--faults", "[{leg: L9, kind: missing}]"]) == 2
    assert capsys.readouterr().err.splitlines()[0] == ("spider repertoire: error: robot description --faults: "
                                                       "faults[0] {leg: L9, kind: missing}: unknown leg 'L9'; legs are L1, L2, L3, L4, R1, R2, R3, R4")
