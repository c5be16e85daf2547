"""Determinism of the headless sim run: same seed and command file -> identical trajectory.tum."""

from __future__ import annotations

from spider.session.options import RunOptions
from spider.session.session import execute

ROUTE = "0 power_on\n0.5 forward 0.15\n3.5 rotate_left 0.5\n6 stop\n"


def test_same_seed_and_command_file_give_identical_trajectories(tmp_path):
    commands = tmp_path / "route.txt"
    commands.write_text(ROUTE)
    outs = []
    for k in range(2):
        out, metrics = execute(RunOptions(world="room", commands=commands, seed=3, out=tmp_path / f"run{k}", progress=False), echo=None)
        assert metrics["scans"] > 25
        outs.append(out)
    first, second = ((o / "trajectory.tum").read_bytes() for o in outs)
    assert len(first.splitlines()) > 25
    assert first == second
    assert (outs[0] / "ground_truth.tum").read_bytes() == (outs[1] / "ground_truth.tum").read_bytes()
