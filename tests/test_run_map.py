"""`spider run --map`: the loop localises on a saved map instead of mapping (the estimator slot)."""

from __future__ import annotations

import json

from spider.cli.main import main
from spider.paths import WORLDS_DIR


def test_spider_run_with_a_map_localises_from_the_spawn_and_reports_the_filter(tmp_path):
    office = WORLDS_DIR / "office.yaml"  # a ROS map_server map made elsewhere (the world's own raster)
    assert main(["run", "--world", "office", "--duration", "20", "--map", str(office), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    loc = m["localization"]
    assert m["ate_rmse_m"] < 0.03 and loc["yaw_rmse_deg"] < 1.0 and loc["converged_s"] == 0.0
    assert loc["filter_updates"] > 10 and loc["particles"]["min"] >= 100
    assert json.loads((tmp_path / "run" / "config.json").read_text())["localization"]["map"] == str(office)


def test_spider_run_global_localisation_converges_on_the_map(tmp_path):
    office = WORLDS_DIR / "office.yaml"
    assert main(["run", "--world", "office", "--duration", "30", "--map", str(office), "--global", "--out", str(tmp_path / "run"), "--quiet"]) == 0
    loc = json.loads((tmp_path / "run" / "metrics.json").read_text())["localization"]
    assert loc["converged_s"] is not None and loc["converged_s"] <= 30.0


def test_localisation_flags_without_a_map_or_with_a_bad_pose_fail_before_the_robot_starts(tmp_path, capsys):
    assert main(["run", "--global", "--out", str(tmp_path / "a"), "--quiet"]) == 2
    assert "--global need --map" in capsys.readouterr().err
    office = str(WORLDS_DIR / "office.yaml")
    assert main(["run", "--world", "office", "--map", office, "--initial-pose", "500,500,0", "--out", str(tmp_path / "b"), "--quiet"]) == 2
    assert "error:" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
