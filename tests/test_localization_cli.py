"""`spider localize LOG --map MAP --out DIR` on a `spider run --record` log, and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spider.cli.main import main


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 20 s office run: its log and the map it saved."""
    out = tmp_path_factory.mktemp("run")
    assert main(["run", "--world", "office", "--duration", "20", "--record", str(out / "log.msgpack"),
                 "--out", str(out), "--quiet"]) == 0
    return out


def test_localize_on_the_run_s_own_map_writes_a_trajectory_and_metrics(recorded: Path, tmp_path: Path):
    out = tmp_path / "loc"
    assert main(["localize", str(recorded / "log.msgpack"), "--map", str(recorded / "map.yaml"), "--out", str(out), "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    lines = [ln for ln in (out / "trajectory.tum").read_text().splitlines() if not ln.startswith("#")]
    assert len(lines) == metrics["scans"] > 80 and (out / "ground_truth.tum").is_file()
    assert metrics["ate_rmse_m"] < 0.03 and metrics["converged_s"] == 0.0
    assert 500 <= metrics["particles"]["min"] <= metrics["particles"]["max"] <= 5000
    assert json.loads((out / "config.json").read_text())["amcl"]["max_beams"] == 60


def test_global_localize_on_the_world_map_converges(recorded: Path, tmp_path: Path):
    out = tmp_path / "glob"
    world = Path(__file__).resolve().parents[1] / "models" / "worlds" / "office.yaml"
    assert main(["localize", str(recorded / "log.msgpack"), "--map", str(world), "--global", "--out", str(out), "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["start"] == "global" and metrics["converged_s"] is not None and metrics["converged_s"] < 15.0


@pytest.mark.parametrize("pose, message", [("40,40,0", "initial pose (40.000, 40.000) is not on a free cell"),
                                           ("1,2", "--initial-pose must be X,Y,YAW")])
def test_a_bad_initial_pose_is_a_clear_error_and_writes_nothing(recorded: Path, tmp_path: Path, capsys, pose: str, message: str):
    out = tmp_path / "bad"
    assert main(["localize", str(recorded / "log.msgpack"), "--map", str(recorded / "map.yaml"), "--initial-pose", pose,
                 "--out", str(out), "--quiet"]) == 2
    assert message in capsys.readouterr().err and not out.exists()


def test_a_corrupt_map_is_a_clear_error_naming_it(recorded: Path, tmp_path: Path, capsys):
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    (tmp_path / "m.pgm").write_bytes(b"P5\n10 10\n255\n")
    assert main(["localize", str(recorded / "log.msgpack"), "--map", str(tmp_path / "m.yaml"), "--out", str(tmp_path / "o")]) == 2
    assert "m.pgm: cannot read image" in capsys.readouterr().err


def test_localize_with_the_icp_refinement_reports_refined_poses(recorded: Path, tmp_path: Path):
    out = tmp_path / "icp"
    assert main(["localize", str(recorded / "log.msgpack"), "--map", str(recorded / "map.yaml"), "--refine", "icp",
                 "--out", str(out), "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    amcl = json.loads((out / "config.json").read_text())["amcl"]
    assert amcl["refine"] is True and amcl["refine_method"] == "icp"
    assert metrics["refined_fraction"] > 0.8 and metrics["ate_rmse_m"] < 0.05  # the map's walls fit: refined, on track
