"""End to end: `spider serve --backend sim` in its own process on loopback, the station stack over
udp://127.0.0.1:PORT walks forward for 10 s and receives scans; it walks as far as in-process."""

import os
import signal
import subprocess
import sys
import time

import numpy as np

from gait.engine import GaitEngine
from spider.session.backends import open_robot
from spider.link.keys import load_key
from spider.runtime.drive import drive, power_on
from spider.runtime.vocabulary import forward

WORLD, SEED, WALK_S, DT = "room", 3, 10.0, 0.02


def walk_forward(robot, truth):
    """The station's loop: gait engine at 50 Hz on the robot's clock; returns (distance [m], scans)."""
    desc = robot.description
    gait = GaitEngine(desc.geometry(), desc.gait_params())
    power_on(robot, gait, DT)
    start = np.asarray(truth(), dtype=float)
    scans = []
    drive(robot, gait, lambda t: forward(), WALK_S, DT, on_tick=lambda k: scans.extend(robot.scans()))
    end = np.asarray(truth(), dtype=float)
    return float(np.hypot(*(end[:2] - start[:2]))), scans


def test_served_sim_walks_over_udp_as_far_as_in_process_and_sends_scans(tmp_path):
    key_file = tmp_path / "link.key"
    load_key(key_file)
    env = dict(os.environ, MUJOCO_GL="egl", BLINKA_SKIP_DEPENDENCY_CHECK="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "spider.cli.main", "serve", "--backend", "sim", "--bind", "127.0.0.1:0", "--world", WORLD,
         "--seed", str(SEED), "--key", str(key_file), "--duration", "60"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        assert "udp://127.0.0.1:" in line, line + proc.stderr.read()
        url = next(w for w in line.split() if w.startswith("udp://"))
        station = open_robot(url, key_file=str(key_file), connect_timeout_s=20.0)
        try:
            time.sleep(0.3)
            over_link, scans = walk_forward(station, lambda: station.status()["truth"])
            time.sleep(0.1)
            status = station.status()
        finally:
            station.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 143 and "stopped" in err  # SIGTERM unwinds through the power-off
    assert "loop thread SCHED_FIFO" in err or "loop thread normal (" in err, err  # the station's real-time measures
    assert status["link_ok"] and status["backend"] == "sim" and status["trips"] == {}
    assert len(scans) >= 0.8 * WALK_S * 5.5 and status["scans_incomplete"] == 0
    assert all(250 < len(s.angles) < 400 and np.isfinite(s.ranges).mean() > 0.5 for s in scans)
    assert status["rx"]["accepted"] > 0.9 * WALK_S / DT and sum(v for k, v in status["rx"].items() if k != "accepted") == 0

    sim = open_robot("sim", world=WORLD, seed=SEED)
    in_process, _ = walk_forward(sim, sim.true_pose)
    sim.close()
    assert in_process > 0.5  # it does walk: about 0.1 m/s
    assert abs(over_link - in_process) < 0.2 * in_process, (over_link, in_process)
