"""The help says what the code does (issue 24, item 13): recordings by suffix, MCAP for localize, the key
fingerprint at connect, one default world, negative coordinates after their flag, ATE from an MCAP."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from spider.cli.inputs import join_negative_values
from spider.cli.main import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def _help(command: str, capsys) -> str:
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_the_help_names_the_recording_formats_and_the_logs_localize_reads(capsys):
    run = _help("run", capsys)
    assert "by suffix: .mcap (MCAP, ROS 2 messages for Foxglove) or .msgpack (the older spider log)" in run
    localize = _help("localize", capsys)
    assert "a CARMEN log, an MCAP recording or a spider msgpack log" in localize
    assert "MCAP recording (.mcap)" in localize
    serve = _help("serve", capsys)
    assert "default room, as run and station" in serve


@pytest.mark.parametrize("argv, attr, value", [
    (["run", "--goal", "-0.45,2.0"], "goal", "-0.45,2.0"),
    (["run", "--goal", "-1,-2,-1.57"], "goal", "-1,-2,-1.57"),
    (["run", "--map", "m.yaml", "--initial-pose", "-1.5,2,0.3"], "initial_pose", "-1.5,2,0.3"),
    (["localize", "log", "--map", "m.yaml", "--out", "o", "--initial-pose", "-.5,-2e-1,3"], "initial_pose", "-.5,-2e-1,3"),
])
def test_a_negative_coordinate_may_follow_its_flag(argv, attr, value, tmp_path, monkeypatch):
    """argparse alone takes '-0.45,2.0' for an option ("expected one argument"); main joins it to its flag."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    (tmp_path / "log").write_text("")
    args = build_parser().parse_args(join_negative_values(argv))
    assert getattr(args, attr) == value
    assert join_negative_values(["run", "--speed", "-3"]) == ["run", "--speed", "-3"]  # a lone number argparse takes itself


def _serve(key: Path, tmp_path: Path) -> tuple[subprocess.Popen, str]:
    env = dict(os.environ, MUJOCO_GL="egl", BLINKA_SKIP_DEPENDENCY_CHECK="1", PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "spider.cli.main", "serve", "--backend", "sim", "--bind", "127.0.0.1:0",
                             "--key", str(key), "--duration", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=tmp_path)
    return proc, proc.stdout.readline()


def test_the_station_side_prints_the_key_fingerprint_serve_prints_and_serve_defaults_to_room(tmp_path, capsys):
    key = tmp_path / "link.key"
    assert main(["pair", "--out", str(key)]) == 0
    paired = capsys.readouterr().out.splitlines()[0]  # spider pair: wrote ... (mode 0600, key FP)
    fp = paired.rsplit("key ", 1)[1].rstrip(")")
    proc, line = _serve(key, tmp_path)
    try:
        assert line.startswith("spider serve: sim robot in world room on udp://127.0.0.1:"), line + proc.stderr.read()
        url = next(w for w in line.split() if w.startswith("udp://"))
        assert line.rstrip().endswith(f"(key {fp})")
        env = dict(os.environ, MUJOCO_GL="egl", BLINKA_SKIP_DEPENDENCY_CHECK="1", PYTHONPATH=str(ROOT))
        done = subprocess.run([sys.executable, "-m", "spider.cli.main", "run", "--backend", url, "--key", str(key),
                               "--route", "room_loop", "--duration", "1", "--quiet", "--out", str(tmp_path / "run")],
                              capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
        assert done.returncode == 0, done.stderr
        assert done.stderr.splitlines()[0] == f"spider: linked to the robot at {url} (key {fp})", done.stderr
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_localize_reports_the_ate_of_an_mcap_recording_that_holds_ground_truth(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "--world", "room", "--duration", "8", "--record", str(run / "run.mcap"), "--quiet", "--out", str(run)]) == 0
    capsys.readouterr()
    out = tmp_path / "loc"
    assert main(["localize", str(run / "run.mcap"), "--map", str(run / "map.yaml"), "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["kind"] == "mcap" and metrics["ate_rmse_m"] < 0.1 and metrics["map_mismatch"] is False
    assert "; ATE " in err and (out / "ground_truth.tum").is_file()
