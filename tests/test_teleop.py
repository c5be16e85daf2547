"""Keyboard teleop: teleop_twist_keyboard keys drive the same loop; an injected key stream walks, turns, stops."""

from __future__ import annotations

import os
import pty
import termios

import numpy as np

from slam.tum import read_tum
from spider.command_source import KeyboardSource, ScriptedKeys, TerminalKeys
from spider.commands.run import RunOptions, execute
from spider.teleop_keys import TeleopState
from spider.vocabulary import ServoPower, Stop, Walk


def _truth(out_dir):
    t, poses = read_tum(out_dir / "ground_truth.tum")
    return t, poses[:, :2], np.unwrap(poses[:, 2])


def test_keys_map_to_commands_as_teleop_twist_keyboard():
    s = TeleopState(linear_mps=0.1, angular_rad_s=0.5)
    s.press("i")
    assert (s.vx, s.vy, s.wz) == (0.1, 0.0, 0.0)
    s.press("q")  # all speeds +10 %, the held direction stays
    assert np.isclose(s.vx, 0.11) and np.isclose(s.angular_rad_s, 0.55)
    s.press("j")
    assert s.vx == 0.0 and np.isclose(s.wz, 0.55)
    s.press(",")
    assert s.vx < 0 and s.wz == 0.0
    s.press("J")  # holonomic: strafe left
    assert s.vy > 0 and s.vx == 0.0
    s.press("k")
    assert (s.vx, s.vy, s.wz) == (0.0, 0.0, 0.0)
    s.press("R")
    assert not s.mapping
    s.press("\x03")
    assert s.quit


def test_power_keys_switch_the_servos_and_the_source_says_so_once():
    source = KeyboardSource(ScriptedKeys([(1.0, "i"), (2.0, "P"), (3.0, "p")]))
    assert source.command(0.5) == Stop()
    assert source.command(1.0) == Walk(vx=0.1)
    assert source.command(2.0) == ServoPower(False)
    assert source.command(2.5) == ServoPower(False)  # limp until power comes back
    assert source.command(3.0) == ServoPower(True)
    assert source.command(3.5) == Stop()  # power on does not resume walking


def test_injected_keys_walk_forward_turn_and_stop(tmp_path):
    keys = ScriptedKeys([(0.5, "i"), (6.0, "j"), (10.0, "k"), (13.0, "\x03")])
    out_dir, metrics = execute(RunOptions(world="room", out=tmp_path / "teleop", progress=False, duration_s=30.0),
                               source=KeyboardSource(keys), echo=None)
    t, xy, yaw = _truth(out_dir)
    assert metrics["sim_s"] < 13.5  # Ctrl-C ended the run
    assert metrics["falls"] == 0
    at = lambda s: int(np.searchsorted(t, s))  # noqa: E731
    forward = xy[at(6.0)] - xy[at(0.5)]
    assert forward[0] > 0.3 and abs(forward[1]) < 0.1  # spawn faces +x: walked forward
    assert abs(yaw[at(6.0)] - yaw[0]) < 0.15
    assert yaw[at(10.0)] - yaw[at(6.0)] > 1.0  # j: turned left (counter-clockwise)
    settle = at(11.5)
    assert np.linalg.norm(xy[-1] - xy[settle]) < 0.01 and abs(yaw[-1] - yaw[settle]) < 0.02  # k: stopped
    for name in ("map.yaml", "trajectory.tum", "metrics.json", "config.json"):
        assert (out_dir / name).is_file()


def test_terminal_keys_read_raw_keys_from_a_pty_and_restore_it():
    master, slave = pty.openpty()
    try:
        before = termios.tcgetattr(slave)
        keys = TerminalKeys(fd=slave)
        assert not termios.tcgetattr(slave)[3] & termios.ICANON  # raw: no line buffering
        os.write(master, b"i,k\x03")
        got = []
        for _ in range(50):
            got += keys.poll(0.0)
            if len(got) >= 4:
                break
        assert got == ["i", ",", "k", "\x03"]
        keys.close()
        assert termios.tcgetattr(slave) == before
    finally:
        os.close(master)
        os.close(slave)
