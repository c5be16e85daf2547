"""`spider run` / `spider teleop` on the real backend (fake PCA9685 bus, own process) power the servos
down on every way out: SIGTERM (kill), SIGHUP (closed SSH session), SIGINT (Ctrl-C), normal end."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _state(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {}


def _default_stop_signals() -> None:
    """The child's stop signals at their defaults (a runner under nohup would hand down an ignored SIGHUP)."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


def _start(tmp_path: Path, *args: str) -> tuple[subprocess.Popen, Path]:
    state = tmp_path / "bus.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT), BLINKA_SKIP_DEPENDENCY_CHECK="1")
    # SIGINT back to its default in the child: a suite started in the background by a non-interactive
    # shell inherits SIGINT ignored, and Python then installs no KeyboardInterrupt handler (Ctrl-C would do nothing)
    proc = subprocess.Popen([sys.executable, "-m", "tests.fakes.real_backend_cli", str(state), *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_stop_signals)
    return proc, state


def _wait_powered(proc: subprocess.Popen, state: Path, timeout_s: float = 180.0) -> None:
    """Until all 24 servo channels pulse (the leg-by-leg power-on has finished)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if sum(v is not None for v in _state(state).values()) == 24:
            return
        if proc.poll() is not None:
            raise AssertionError(f"exited early ({proc.returncode}): {proc.stderr.read()}")
        time.sleep(0.05)
    proc.kill()
    raise AssertionError("the servos never all came on")


def _finish(proc: subprocess.Popen, timeout_s: float = 240.0) -> str:
    """The process's stderr once it has exited (generous timeout: a loaded 2-core machine); never leaves it running."""
    try:
        return proc.communicate(timeout=timeout_s)[1]
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError(f"still running {timeout_s} s after the signal: {proc.communicate()[1][-2000:]}") from None


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_spider_run_on_the_real_backend_powers_every_channel_off_when_signalled(tmp_path, sig):
    commands = tmp_path / "walk.txt"
    commands.write_text("0 power_on\n1 forward 0.1\n")
    proc, state = _start(tmp_path, "run", "--backend", "real", "--no-lidar", "--commands", str(commands), "--duration", "600",
                         "--out", str(tmp_path / "out"), "--quiet")
    _wait_powered(proc, state)
    time.sleep(0.5)  # walking
    proc.send_signal(sig)
    err = _finish(proc)
    channels = _state(state)
    assert len(channels) == 32 and all(v is None for v in channels.values()), (channels, err)  # all 32 full-off
    assert proc.returncode == 128 + sig, err
    # every stop signal ends the run as Ctrl-C does: the outputs are written and say which signal it was
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["interrupted"] == signal.Signals(sig).name


def test_spider_run_on_the_real_backend_powers_off_at_its_normal_end(tmp_path):
    commands = tmp_path / "walk.txt"
    commands.write_text("0 power_on\n1 forward 0.1\n3 stop\n")
    proc, state = _start(tmp_path, "run", "--backend", "real", "--no-lidar", "--commands", str(commands),
                         "--out", str(tmp_path / "out"), "--quiet")
    _wait_powered(proc, state)
    err = _finish(proc)
    assert proc.returncode == 0, err
    assert all(v is None for v in _state(state).values())
