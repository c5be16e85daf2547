"""Keyboard teleop: teleop_twist_keyboard keys drive the same loop; an injected key stream walks, turns, stops."""

from __future__ import annotations

import fcntl
import os
import pty
import select
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import numpy as np

from slam.tum import read_tum
from spider.runtime.command_source import KeyboardSource, ScriptedKeys, TerminalKeys
from spider.session.options import RunOptions
from spider.session.session import execute
from spider.runtime.keyboard import HELP as KEYS_HELP
from spider.runtime.keyboard import TeleopState
from spider.runtime.vocabulary import ServoPower, SetMapping, Stop, Walk

ROOT = Path(__file__).resolve().parents[1]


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
    assert source.command(0.5) is None  # a person source: no opinion until the first key
    assert source.command(1.0) == Walk(vx=0.1)
    assert source.command(2.0) == ServoPower(False)
    assert source.command(2.5) == ServoPower(False)  # limp until power comes back
    assert source.command(3.0) == ServoPower(True)
    assert source.command(3.5) == Stop()  # power on does not resume walking


def test_mapping_keys_become_set_mapping_events_and_the_stop_key_holds_stop():
    source = KeyboardSource(ScriptedKeys([(1.0, "R"), (2.0, "R"), (3.0, "r"), (4.0, "k")]))
    assert source.command(0.5) is None and source.events() == []
    assert source.command(1.0) == Stop()  # a key was pressed: the person holds Stop
    assert source.command(2.0) == Stop() and source.events() == [SetMapping(False)]  # once, not per key
    assert source.command(3.0) == Stop() and source.events() == [SetMapping(True)]
    assert source.command(4.0) == Stop() and source.command(9.0) == Stop() and source.events() == []


def test_injected_keys_walk_forward_turn_and_stop(tmp_path):
    keys = ScriptedKeys([(0.5, "i"), (6.0, "j"), (10.0, "k"), (11.0, "R"), (13.0, "\x03")])
    out_dir, metrics = execute(RunOptions(world="room", out=tmp_path / "teleop", progress=False, duration_s=30.0),
                               persons=[KeyboardSource(keys)], echo=None, scripted=False)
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
    # R at 11 s stopped mapping: the scans of the last 2 s reached the loop but not SLAM
    assert metrics["scans"] - metrics["scans_mapped"] >= 8 and metrics["scans_mapped"] >= 50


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


def _line_starts(raw: bytes) -> list[tuple[int, str]]:
    """What a terminal shows: (column where each printed line starts, its text), for output read off a pty.

    Follows the cursor as a terminal does: "\\r" to column 0, "\\n" one row down in the same column,
    CSI escape sequences (erase line, colours) move nothing, other characters one column right.
    """
    text = raw.decode("utf-8", "replace")
    rows: list[tuple[int, str]] = []
    col, start, line, i = 0, None, "", 0
    while i < len(text):
        ch = text[i]
        if ch == "\x1b" and i + 1 < len(text) and text[i + 1] == "[":
            i += 2
            while i < len(text) and not text[i].isalpha():
                i += 1
        elif ch == "\r":
            col = 0
        elif ch == "\n":
            if line.strip():
                rows.append((start, line))
            start, line = None, ""
        elif ch.isprintable():
            if start is None:
                start = col
            line += ch
            col += 1
        i += 1
    if line.strip():
        rows.append((start, line))
    return rows


def test_spider_teleop_in_a_160_column_terminal_prints_every_line_from_column_0(tmp_path):
    """The key help, the status line and the summary, read through a pty as a terminal would show them."""
    pid, master = pty.fork()
    if pid == 0:  # the child: spider teleop on the pty's slave end
        os.environ.update(MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
        os.execv(sys.executable, [sys.executable, "-m", "spider.cli.main", "teleop", "--duration", "4", "--out", str(tmp_path / "t")])
    fcntl.ioctl(master, termios.TIOCSWINSZ, struct.pack("HHHH", 50, 160, 0, 0))  # a wide terminal, as in tmux
    out, t0, sent = b"", time.monotonic(), False
    try:
        while time.monotonic() - t0 < 120:
            if select.select([master], [], [], 0.2)[0]:
                try:
                    data = os.read(master, 4096)
                except OSError:
                    break  # the child closed the pty
                if not data:
                    break
                out += data
            if not sent and b"anything else" in out:
                time.sleep(1.0)
                os.write(master, b"i")  # a key: the status line says what it did
                sent = True
    finally:
        _, status = os.waitpid(pid, 0)
        os.close(master)
    assert os.waitstatus_to_exitcode(status) == 0, out
    rows = _line_starts(out)
    texts = [t for _, t in rows]
    for help_line in KEYS_HELP.splitlines():
        assert help_line.rstrip() in [t.rstrip() for t in texts], (help_line, texts)
    assert any(t.startswith("walk vx=+0.10") for t in texts), texts  # the key's status line
    assert any(t.startswith("results in") for t in texts), texts
    assert [(c, t) for c, t in rows if c != 0] == []  # no staircase: every line starts at column 0
