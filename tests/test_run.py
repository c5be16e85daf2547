"""`spider run`: the default run's code path, shortened to 30 s of sim, with every output checked.

Runs through the CLI with the defaults (sim backend, room world, route room_loop, ./runs/<timestamp>/
under the current folder) plus --duration 30, --rrd and --record.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from slam.map_io import read_map
from slam.spider_log import load_log
from slam.tum import read_tum
from spider.cli.main import main

ENTITIES = (
    "/world/map", "/world/spider", "/world/spider/body", "/world/spider/legs", "/world/spider/lidar",
    "/world/trajectory/slam", "/world/trajectory/truth", "/plots/gait_phase", "/plots/servo_targets",
    "/slam/correlation_grid", "/slam/score_grid",
)


def _rerun_cli() -> str:
    exe = Path(sys.executable).parent / "rerun"
    return str(exe) if exe.exists() else shutil.which("rerun")


def _tum(path: Path) -> np.ndarray:
    """(N, 4) rows t, x, y, yaw read with the project's TUM reader (it checks format and quaternions)."""
    stamps, poses = read_tum(path)
    assert np.all(np.isfinite(poses))
    return np.column_stack([stamps, poses])


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("cwd")
    rrd, record = cwd / "run.rrd", cwd / "run.msgpack"
    import os

    old = os.getcwd()
    os.chdir(cwd)
    try:
        code = main(["run", "--duration", "30", "--rrd", str(rrd), "--record", str(record), "--quiet"])
    finally:
        os.chdir(old)
    assert code == 0
    runs = sorted((cwd / "runs").iterdir())
    assert len(runs) == 1  # the default --out: ./runs/<timestamp>/
    return runs[0], rrd, record


def test_the_default_run_writes_every_output_and_they_parse(default_run, capsys):
    out, _, _ = default_run
    grid = read_map(out / "map.yaml")
    assert grid.occupied().sum() > 100 and grid.resolution == 0.05
    for name in ("map.pgm", "map.png"):
        assert Image.open(out / name).size == (grid.shape[1], grid.shape[0])
    traj, odom, truth = (_tum(out / n) for n in ("trajectory.tum", "odometry.tum", "ground_truth.tum"))
    assert np.array_equal(traj[:, 0], truth[: len(traj), 0])  # one pose per scan, at the scan's stamp
    assert len(traj) > 150 and len(odom) == len(truth) >= len(traj)
    config = json.loads((out / "config.json").read_text())
    assert config["backend"] == "sim" and config["world"] == "room" and config["slam_runner"] == "in-step"
    assert config["commands"] and config["slam"]["front_end"] and config["gait"]["pattern"]
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("sim_s", "wall_s", "rtf", "scans", "distance_m", "falls", "ate_rmse_m", "map_precision", "map_recall", "map_chamfer_m"):
        assert metrics[key] is not None, key
    assert abs(metrics["sim_s"] - 30.0) < 0.05 and metrics["scans"] == len(truth)
    assert metrics["falls"] == 0 and metrics["distance_m"] > 3.0


def test_the_default_run_is_accurate(default_run):
    metrics = json.loads((default_run[0] / "metrics.json").read_text())
    assert metrics["ate_rmse_m"] <= 0.05
    assert metrics["map_precision"] >= 0.9
    assert metrics["ate_rmse_m"] < metrics["odometry_ate_rmse_m"]  # SLAM beats dead reckoning


def test_the_record_log_holds_every_scan_and_spider_slam_replays_it(default_run, tmp_path):
    out, _, record = default_run
    header, scans = load_log(record)  # the reader `spider slam` uses
    assert header["format"] == "spider-log" and header["world"] == "room"
    assert len(scans) == json.loads((out / "metrics.json").read_text())["scans"]
    assert len(scans[0].ranges) >= 300 and scans[0].odom_pose is not None
    truth = _tum(out / "ground_truth.tum")
    assert np.allclose(scans[0].truth_pose[:2], truth[0, 1:3], atol=1e-6)
    assert main(["slam", str(record), "--out", str(tmp_path / "replay")]) == 0
    replay = _tum(tmp_path / "replay" / "trajectory.tum")
    assert len(replay) == len(scans)
    assert np.sqrt(np.mean(np.sum((replay[:, 1:3] - truth[:, 1:3]) ** 2, axis=1))) <= 0.05  # replay is as good


def test_the_rrd_loads_in_rerun_and_holds_the_named_entities(default_run):
    _, rrd, _ = default_run
    cli = _rerun_cli()
    verify = subprocess.run([cli, "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr
    printed = subprocess.run([cli, "rrd", "print", "-v", str(rrd)], capture_output=True, text=True, timeout=120)
    assert printed.returncode == 0, printed.stderr
    for entity in ENTITIES:
        assert f"{entity}@" in printed.stdout, entity
    headers = subprocess.run([cli, "rrd", "print", "-vv", str(rrd)], capture_output=True, text=True, timeout=120)
    assert "index_name: robot_time" in headers.stdout  # one timeline on robot time
