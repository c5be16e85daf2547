"""Errors of ours end a command with one `spider CMD: error: ...` line and exit code 2, never a traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from spider.cli.main import is_our_error
from spider.errors import ConfigError
from spider.paths import DEFAULT_DESCRIPTION

ROOT = Path(__file__).resolve().parents[1]


def _spider(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "spider.cli.main", *args], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=300)


def test_a_typo_in_the_gait_section_is_one_error_line_naming_file_and_key(tmp_path):
    raw = yaml.safe_load(DEFAULT_DESCRIPTION.read_text())
    raw["gait"]["step_hight_m"] = 0.03
    bad = tmp_path / "spider.yaml"
    bad.write_text(yaml.safe_dump(raw))
    done = _spider("run", "--description", str(bad), "--duration", "1", "--out", str(tmp_path / "out"), "--quiet", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].startswith(f"spider run: error: robot description {bad}: gait: unknown gait setting(s) step_hight_m")
    assert not (tmp_path / "out").exists()  # nothing started, nothing written


def _raised(fn, *args) -> BaseException:
    try:
        fn(*args)
    except BaseException as exc:  # noqa: BLE001 - the test inspects what was raised
        return exc
    raise AssertionError("nothing raised")


def test_value_errors_of_gait_and_slam_are_ours_and_others_are_bugs():
    from gait.phase import pattern
    from slam.pose_graph import PoseGraph

    assert is_our_error(_raised(pattern, "trot"))  # gait raises ValueError for a bad name
    assert is_our_error(_raised(lambda: PoseGraph(robust_kernel="nope")))
    assert is_our_error(ConfigError("x"))
    assert not is_our_error(_raised(int, "x"))  # raised outside the project: a bug, keeps its traceback
    assert not is_our_error(_raised(lambda: {}["k"]))


@pytest.mark.parametrize("argv", [["run", "--duration", "-1"], ["run", "--world", "atlantis"]])
def test_bad_options_are_one_error_line(tmp_path, argv):
    done = _spider(*argv, "--out", str(tmp_path / "o"), "--quiet", cwd=tmp_path)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "error:" in done.stderr, done.stderr
