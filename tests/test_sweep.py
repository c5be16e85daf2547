"""`spider sweep`: gait trials measured in the twin, a real Ray Tune run on a local Ray, its outputs."""

import csv
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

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

from gait.params import gait_params_from  # noqa: E402
from spider.cli.main import main  # noqa: E402
from spider.session.sweep_report import best_gait, best_row, gait_section, replace_gait_section  # noqa: E402
from spider.robot.description import load_description  # noqa: E402
from spider.paths import DEFAULT_DESCRIPTION  # noqa: E402
from spider_sim.envs.gait_eval import evaluate_gait  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def ray_cluster_on_loopback():
    """An existing Ray cluster (`ray start --head`, one node, loopback only) in its own process."""
    port = _free_port()
    env = {**os.environ, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
    head = subprocess.Popen(
        [str(Path(sys.executable).with_name("ray")), "start", "--head", "--block", f"--port={port}", "--num-cpus=2",
         "--include-dashboard=false", "--disable-usage-stats"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.5)
    yield f"127.0.0.1:{port}"
    head.terminate()  # `ray start --block` stops the cluster's processes on SIGTERM
    try:
        head.wait(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(head.pid, signal.SIGKILL)


def test_a_sweep_joins_an_existing_ray_cluster_with_address(ray_cluster_on_loopback, tmp_path):
    assert not ray.is_initialized()
    out = tmp_path / "cluster"
    argv = ["sweep", "--address", ray_cluster_on_loopback, "--samples", "2", "--patterns", "tetrapod",
            "--duration-s", "0.6", "--warmup-s", "0.4", "--out", str(out)]
    assert main(argv) == 0
    with (out / "results.csv").open() as f:
        assert len(list(csv.DictReader(f))) == 2
    assert not ray.is_initialized()  # the driver left the cluster


@pytest.fixture(scope="module")
def local_ray():
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)  # a new instance, never a running one
    yield
    ray.shutdown()


def test_a_two_trial_sweep_on_local_ray_writes_table_plot_and_best_gait(local_ray, tmp_path):
    out = tmp_path / "sweep"
    argv = ["sweep", "--samples", "2", "--patterns", "tetrapod", "ripple", "--duration-s", "1.0", "--warmup-s", "0.4",
            "--speed-mps", "0.08", "0.15", "--step-height-m", "0.03", "0.05", "--out", str(out)]
    assert main(argv) == 0
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2
    for row in rows:
        assert row["pattern"] in ("tetrapod", "ripple")
        assert 0.03 <= float(row["step_height_m"]) <= 0.05 and 0.08 <= float(row["command_vx_mps"]) <= 0.15
        assert float(row["speed_mps"]) > 0.03 and 0.0 < float(row["cot"]) < 20.0  # they really walked
    from PIL import Image

    assert Image.open(out / "speed_vs_cot.png").size == (600, 450)
    gait = yaml.safe_load((out / "best_gait.yaml").read_text())["gait"]
    params = gait_params_from(gait, 0.15, 0.11, 0.012)  # the description's gait format parses
    assert params.pattern in ("tetrapod", "ripple") and params.step_height_m == pytest.approx(gait["step_height_m"])


def test_evaluate_gait_measures_a_walking_tetrapod():
    r = evaluate_gait("tetrapod", 0.8, 0.5, 0.04, command_vx_mps=0.1, duration_s=2.0, warmup_s=0.5)
    assert not r["fell"] and r["speed_error"] < 0.2
    assert 0.2 < r["cot"] < 10.0 and r["mean_power_w"] > 0.5 and r["max_tilt_deg"] < 5.0
    assert 0 < r["score"] < r["speed_mps"]  # a walking gait scores; cost of transport and tilt only take away
    slow = evaluate_gait("tetrapod", 0.8, 0.5, 0.04, command_vx_mps=0.05, duration_s=2.0, warmup_s=0.5)
    assert not slow["fell"] and slow["speed_mps"] < r["speed_mps"] and slow["score"] < r["score"]  # prefers faster


def _row(pattern, speed, cot, fell=False, **extra):
    return {"pattern": pattern, "cycle_time_s": 0.8, "duty_factor": 0.5, "step_height_m": 0.04, "speed_mps": speed,
            "cot": cot, "fell": fell, "score": 0.0 if fell else speed / (1 + cot), **extra}


def test_the_best_trial_never_is_one_that_fell():
    rows = [_row("tetrapod", 0.3, 0.5, fell=True), _row("ripple", 0.1, 1.0), _row("tetrapod", 0.2, 4.0)]
    assert best_row(rows)["pattern"] == "ripple"
    assert best_row(rows, "cot")["cot"] == 1.0 and best_row(rows, "speed_mps")["speed_mps"] == 0.2
    assert best_row([rows[0]]) is None


def test_the_best_gait_replaces_only_the_gait_section_of_a_description(tmp_path):
    path = tmp_path / "spider.yaml"
    shutil.copy(DEFAULT_DESCRIPTION, path)
    before = load_description(path)
    rows = [_row("ripple", 0.12, 0.9, cycle_time_s=1.1, duty_factor=0.7), _row("tetrapod", 0.1, 2.0)]
    replace_gait_section(path, gait_section(best_gait(rows, base=before.gait_defaults), "test"))
    after = load_description(path)
    assert after.gait_defaults["pattern"] == "ripple" and after.gait_defaults["cycle_time_s"] == 1.1
    assert after.gait_defaults["patterns"]["tetrapod"] == {"cycle_time_s": 0.8, "duty_factor": 0.5}
    assert set(before.gait_defaults) <= set(after.gait_defaults)  # keys the sweep does not search stay
    untouched = set(before.gait_defaults.get("patterns") or {}) - {"ripple", "tetrapod"}
    for name in untouched:
        assert after.gait_defaults["patterns"][name] == before.gait_defaults["patterns"][name]
    np.testing.assert_array_equal(after.trim_deg, before.trim_deg)
    np.testing.assert_array_equal(after.channel, before.channel)
    assert after.stance_body_height_m == before.stance_body_height_m


def test_only_local_and_loopback_ray_addresses_are_kept_on_loopback():
    from spider.cli.sweep import on_loopback

    assert on_loopback(None) and on_loopback("127.0.0.1:6379") and on_loopback("ray://localhost:10001")
    assert not on_loopback("ray://10.0.0.5:10001") and not on_loopback("head.cluster:6379")
