"""The shadow twin: a nominal twin fed the robot's joint targets sees damage, tells a collision from it, never delays a tick."""

import json
import math
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from spider.link.keys import load_key
from spider.paths import ROOT
from spider.runtime.stream import StateStream
from spider.session.options import RunOptions
from spider.session.session import build
from spider.twin.shadow import ShadowTwin
from spider_sim.shadow_model import ShadowModel
from spider_sim.worlds.world import MovableBox, World, load_world
from fault_descriptions import description_with

ENV = dict(os.environ, MUJOCO_GL="egl", BLINKA_SKIP_DEPENDENCY_CHECK="1")


def run_over_the_link(tmp_path, description, name, duration_s=12.0):
    """`spider serve --backend sim --description D` on loopback, `spider run --backend udp://...` (shadow on by default)."""
    key = tmp_path / "link.key"
    load_key(key)
    serve = subprocess.Popen(
        [sys.executable, "-m", "spider.cli.main", "serve", "--backend", "sim", "--bind", "127.0.0.1:0", "--world", "room",
         "--key", str(key), "--description", str(description), "--duration", "120"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        line = serve.stdout.readline()
        assert "udp://127.0.0.1:" in line, line + serve.stderr.read()
        url = next(w for w in line.split() if w.startswith("udp://"))
        out = tmp_path / f"run_{name}"
        run = subprocess.run([sys.executable, "-m", "spider.cli.main", "run", "--backend", url, "--key", str(key),
                              "--route", "room_loop", "--duration", str(duration_s), "--quiet", "--out", str(out)],
                             capture_output=True, text=True, env=ENV, timeout=240)
        assert run.returncode == 0, run.stderr
    finally:
        serve.send_signal(signal.SIGTERM)
        serve.communicate(timeout=30)
    return json.loads((out / "metrics.json").read_text())


def test_over_the_link_a_limp_femur_raises_a_damage_alarm_and_a_nominal_robot_none(tmp_path):
    limp = description_with(tmp_path, [{"servo": "L2.femur", "kind": "limp"}], "limp")
    nominal = description_with(tmp_path, [], "nominal")
    damaged = run_over_the_link(tmp_path, limp, "limp")["twin"]
    healthy = run_over_the_link(tmp_path, nominal, "nominal")["twin"]
    assert set(damaged) >= {"alarms", "diagnosis", "residual"}
    assert damaged["alarms"], damaged["residual"]
    first = damaged["alarms"][0]
    assert set(first) == {"t_s", "kind", "detail"} and first["kind"] == "damage", first
    assert first["t_s"] - damaged["start_t_s"] < 12.0  # robot time; the route walks from 1 s, the first full window at about 5 s
    if damaged["diagnosis"]:  # once spider_sim/diagnosis.py is there, it names the leg
        assert damaged["diagnosis"][0]["ranked"][0]["fault"].startswith("L2"), damaged["diagnosis"]
    else:
        assert damaged["diagnosis_state"] in ("unavailable", "running", "failed")
    assert healthy["alarms"] == [], healthy["alarms"]
    assert healthy["residual"]["windows"] > 40 and healthy["processed"] > 0.8 * 12 * 50  # a residual at 10 Hz from about 5 s


def test_a_box_put_in_the_path_is_a_collision_not_damage(tmp_path):
    room = load_world("room")
    world = World(name="room_box", yaml_path=room.yaml_path, grid=room.grid, spawn=room.spawn, movable=(MovableBox(0.25, 0.25, 0.4),))
    opts = RunOptions(backend="sim", route="room_loop", duration_s=14.0, seed=1, out=tmp_path / "box", progress=False, shadow=True,
                      record=tmp_path / "box.mcap")
    session = build(opts, world=world)

    def drop(loop):
        x, y, yaw = session.robot.true_pose()
        session.robot.place_box(0, x + 0.55 * math.cos(yaw), y + 0.55 * math.sin(yaw), yaw)

    session.loop.at(9.0, drop)
    session.run()
    alarms = session.twin.metrics()["alarms"]
    assert alarms and all(a["t_s"] >= 9.0 for a in alarms), alarms
    assert alarms[0]["kind"] == "collision", alarms
    assert "obstacle" in alarms[0]["detail"]
    assert not [a for a in alarms if a["kind"] == "damage"], alarms
    # the recording's /spider/twin topic carries the residual and the alarm (spider_msgs/TwinStatus)
    with open(tmp_path / "box.mcap", "rb") as f:
        msgs = [(m.schema.name, m.decoded_message) for m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=["/spider/twin"])]
    assert msgs and all(name == "spider_msgs/msg/TwinStatus" for name, _ in msgs)
    kinds = [m.alarm_kind for _, m in msgs if m.alarm]
    assert kinds and kinds[0] == "collision"
    assert max(m.translation_m for _, m in msgs if m.has_residual) > 0.1


class SlowShadowModel(ShadowModel):
    """A predictor far slower than the sim (100 ms a tick, ~200x real time behind): its reader must fall behind."""

    def step(self, q_targets, powered, dt):  # noqa: ANN001, ANN201
        import time

        time.sleep(0.1)
        return super().step(q_targets, powered, dt)


def test_the_shadow_never_delays_a_tick_a_slow_reader_loses_snapshots_counted(tmp_path):
    """The twin reads a bounded queue: in a sim run faster than it, it drops (counted) and restarts its window;
    the run itself is the same as without it (same ground truth at every scan)."""
    def run(shadow):
        opts = RunOptions(backend="sim", route="room_loop", duration_s=6.0, seed=2, out=tmp_path / f"s{shadow}", progress=False,
                          shadow=False)
        session = build(opts)
        twin = None
        if shadow:
            twin = ShadowTwin(SlowShadowModel(), session.stream, maxlen=1)
            session.loop.twin = twin
            twin.start()
        session.run()
        if twin is not None:
            twin.close()
        return np.asarray(session.loop.record.truth_at_scan), twin

    alone, _ = run(False)
    beside, twin = run(True)
    assert twin.dropped > 0 and twin.gaps > 0 and twin.processed + twin.dropped == 6.0 * 50
    np.testing.assert_array_equal(alone, beside)


def test_in_a_realtime_run_the_shadow_adds_no_overruns(tmp_path):
    def overruns(flag):
        out = tmp_path / flag
        r = subprocess.run([sys.executable, "-m", "spider.cli.main", "run", "--realtime", flag, "--duration", "6", "--quiet",
                            "--out", str(out)], capture_output=True, text=True, env=ENV, timeout=120)
        assert r.returncode == 0, r.stderr
        return json.loads((out / "metrics.json").read_text())

    without, with_ = overruns("--no-shadow"), overruns("--shadow")
    assert "twin" not in without and with_["twin"]["dropped"] == 0
    assert with_["tick_overruns"] <= without["tick_overruns"] + 2, (with_["tick_overruns"], without["tick_overruns"])
    assert with_["twin"]["cpu_per_sim_s"] < 0.15


def test_a_shadow_description_without_the_shadow_is_one_clean_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "spider.cli.main", "run", "--shadow-description", "models/spider.yaml",
                        "--duration", "1", "--quiet", "--out", str(tmp_path / "x")], capture_output=True, text=True, env=ENV,
                       timeout=60, cwd=ROOT)
    assert r.returncode == 2
    assert r.stderr.splitlines()[0] == ("spider run: error: --shadow-description needs the shadow twin "
                                        "(--shadow; it is off by default in the sim)")
    assert not (tmp_path / "x").exists()


def run_with_fault_at(tmp_path, faults, t_fault, duration_s, world="room", seed=3):
    """A sim session with the shadow twin in step, on the world's own route; ``faults`` switched on mid-walk at ``t_fault``."""
    opts = RunOptions(backend="sim", world=world, duration_s=duration_s, seed=seed, out=tmp_path / "run", progress=False, shadow=True)
    session = build(opts)

    def switch(loop):
        for f in faults:
            loop.robot.inject_fault(f)

    session.loop.at(t_fault, switch)
    session.run()
    return session.twin.metrics()


def test_a_slippery_floor_mid_walk_is_a_slip_within_5_s(tmp_path):
    """Every foot's sliding friction 0.05 from 10 s on the office route's straight: the feet keep cycling, the robot
    goes less far, it does not turn. (At 0.15 a straight walk loses 2.4 %, under the nominal noise: see docs/design.md.)"""
    m = run_with_fault_at(tmp_path, [{"leg": leg, "kind": "friction", "sliding": 0.05}
                                     for leg in ("L1", "L2", "L3", "L4", "R1", "R2", "R3", "R4")], 10.0, 15.5, world="office")
    alarms = m["alarms"]
    assert alarms and all(a["t_s"] >= 10.0 for a in alarms), alarms
    assert alarms[0]["t_s"] <= 15.0 and alarms[0]["kind"] == "slip", alarms
    assert not [a for a in alarms if a["kind"] == "damage"], alarms


def test_a_weak_rear_leg_limp_mid_walk_is_damage_within_5_s(tmp_path):
    """A limp rear coxa turns the robot 0.026 rad in 5 s, under the old 0.03 rad threshold (missed there); with the
    turn gain and the combined score (spider/twin/alarm.py) it is damage within 5 s."""
    m = run_with_fault_at(tmp_path, [{"servo": "L4.coxa", "kind": "limp"}], 10.0, 15.5, world="office")
    alarms = m["alarms"]
    assert alarms and all(a["t_s"] >= 10.0 for a in alarms), alarms
    assert alarms[0]["t_s"] <= 15.0 and alarms[0]["kind"] == "damage", alarms
