"""SIGTERM, SIGHUP and SIGINT end every long command as Ctrl-C does: outputs written, metrics naming the signal,
one clean line on stderr, exit code 128 + n. Each command runs in its own process and is signalled once it is
running (a progress line, the URL, a state message: never a fixed sleep alone)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
INTEL = ROOT / "data" / "datasets" / "intel.log.gz"
ENV = dict(os.environ, PYTHONPATH=str(ROOT), MUJOCO_GL="egl", BLINKA_SKIP_DEPENDENCY_CHECK="1")


def _default_stop_signals() -> None:
    """In the child: the stop signals at their defaults. A test runner started under nohup (SIGHUP ignored)
    or from a shell that ignores SIGINT in background jobs hands the ignore down, and the product keeps an
    ignored signal ignored (spider/robot/lifecycle.py): the signal this test sends would never arrive."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


class Command:
    """A `spider` command in its own process; stdout and stderr read as they come (tqdm's \\r updates too)."""

    def __init__(self, *args: str) -> None:
        # SIGINT back to its default: a suite started in the background by a non-interactive shell inherits it
        # ignored, and an ignored signal stays ignored in the child (as `nohup` relies on for SIGHUP)
        self.proc = subprocess.Popen([sys.executable, "-m", "spider.cli.main", *args], cwd=ROOT, env=ENV,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     preexec_fn=_default_stop_signals)
        self.out, self.err = bytearray(), bytearray()
        self._readers = [threading.Thread(target=self._read, args=(f, buf), daemon=True)
                         for f, buf in ((self.proc.stdout, self.out), (self.proc.stderr, self.err))]
        for t in self._readers:
            t.start()

    @staticmethod
    def _read(f, buf: bytearray) -> None:
        while chunk := f.read1(4096):
            buf.extend(chunk)

    @property
    def stderr(self) -> str:
        return self.err.decode(errors="replace")

    @property
    def stdout(self) -> str:
        return self.out.decode(errors="replace")

    def wait_for(self, pattern: str, where: str = "stderr", timeout_s: float = 240.0) -> re.Match:
        """The last match of ``pattern`` once there is one (the process is running); fails if it exits first."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            found = list(re.finditer(pattern, getattr(self, where)))
            if found:
                return found[-1]
            if self.proc.poll() is not None:
                time.sleep(0.2)
                raise AssertionError(f"exited ({self.proc.returncode}) before {pattern!r}: {self.stderr[-3000:]}")
            time.sleep(0.1)
        self.proc.kill()
        raise AssertionError(f"no {pattern!r} in {timeout_s} s: {self.stderr[-3000:]}")

    def stop(self, sig: int, timeout_s: float = 240.0) -> int:
        """Send ``sig``, wait for the exit; the exit code (never leaves the process running)."""
        self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise AssertionError(f"still running {timeout_s} s after {sig!r}: {self.stderr[-3000:]}") from None
        for t in self._readers:
            t.join(5.0)
        return code


def assert_one_clean_line(cmd: Command, name: str, sig: int) -> None:
    """No traceback on stderr, and exactly one line saying which signal ended the command."""
    err = cmd.stderr
    assert "Traceback" not in err and "Error" not in err, err[-3000:]
    lines = [ln.strip() for ln in re.split(r"[\r\n]", err) if "interrupted" in ln]
    assert lines == [f"spider {name}: interrupted by {signal.Signals(sig).name}"], err[-3000:]


def _metrics(path: Path) -> dict:
    return json.loads(path.read_text())


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_spider_run_realtime_stopped_by_a_signal_writes_its_outputs_and_exits_128_plus_n(tmp_path, sig):
    out = tmp_path / "run"
    cmd = Command("run", "--realtime", "--duration", "300", "--out", str(out), "--record", str(tmp_path / "run.mcap"))
    cmd.wait_for(r"\| ([3-9]|[1-9]\d+)\.\d/300\.0 s sim")  # walking for 3 s of the wall clock
    assert cmd.stop(sig) == 128 + sig
    assert_one_clean_line(cmd, "run", sig)
    metrics = _metrics(out / "metrics.json")
    assert metrics["interrupted"] == signal.Signals(sig).name and 3.0 <= metrics["sim_s"] < 60.0 and metrics["scans"] >= 10
    for name in ("map.yaml", "map.pgm", "trajectory.tum", "odometry.tum", "ground_truth.tum", "trajectory.png", "config.json"):
        assert (out / name).is_file(), name
    assert "interrupted by " + signal.Signals(sig).name in cmd.stdout  # the summary says so
    assert (tmp_path / "run.mcap").stat().st_size > 10_000  # the recording was closed, not cut


def test_spider_run_in_step_on_ctrl_c_ends_between_two_ticks_and_exits_130(tmp_path):
    out = tmp_path / "run"
    cmd = Command("run", "--duration", "600", "--out", str(out))
    cmd.wait_for(r"\| ([2-9]|[1-9]\d+)\.\d/600\.0 s sim")
    assert cmd.stop(signal.SIGINT) == 130
    assert_one_clean_line(cmd, "run", signal.SIGINT)
    metrics = _metrics(out / "metrics.json")
    assert metrics["interrupted"] == "SIGINT" and metrics["sim_s"] < 600 and metrics["scans_mapped"] == metrics["scans"] > 5
    assert abs(metrics["ticks"] - 50 * metrics["sim_s"]) <= 1  # the loop ended at a tick boundary, as at its duration


def test_spider_station_on_sigterm_writes_the_session_and_exits_143(tmp_path):
    from websockets.sync.client import connect

    out = tmp_path / "station"
    cmd = Command("station", "--bind", "127.0.0.1:0", "--out", str(out))
    url = cmd.wait_for(r"open (http://\S+)", where="stdout").group(1)
    base, token = url.split("/?token=")
    with connect(base.replace("http", "ws") + f"/ws?token={token}", open_timeout=60) as ws:
        while json.loads(ws.recv(timeout=60))[0] != "state":  # the loop is running
            pass
    assert cmd.stop(signal.SIGTERM) == 143
    assert_one_clean_line(cmd, "station", signal.SIGTERM)
    assert f"spider station: stopped; outputs in {out}" in cmd.stderr
    metrics = _metrics(out / "metrics.json")
    assert metrics["interrupted"] == "SIGTERM" and metrics["ticks"] > 0
    assert (out / "trajectory.tum").is_file() and (out / "config.json").is_file()


def test_spider_serve_on_sighup_powers_down_says_so_and_exits_129(tmp_path):
    cmd = Command("serve", "--backend", "sim", "--bind", "127.0.0.1:0", "--key", str(tmp_path / "link.key"))
    cmd.wait_for(r"spider serve: loop thread")
    assert cmd.stop(signal.SIGHUP) == 129
    assert_one_clean_line(cmd, "serve", signal.SIGHUP)
    assert "spider serve: stopped {" in cmd.stderr


def test_spider_teleop_on_sighup_restores_the_terminal_writes_its_outputs_and_exits_129(tmp_path):
    import fcntl
    import pty
    import select
    import struct
    import termios

    out = tmp_path / "teleop"
    pid, master = pty.fork()
    if pid == 0:  # the child: spider teleop on the pty's slave end
        os.environ.update(ENV)
        _default_stop_signals()
        os.execv(sys.executable, [sys.executable, "-m", "spider.cli.main", "teleop", "--out", str(out)])
    fcntl.ioctl(master, termios.TIOCSWINSZ, struct.pack("HHHH", 50, 160, 0, 0))
    text, t0, sent, walking, signalled = b"", time.monotonic(), False, None, False
    try:
        while time.monotonic() - t0 < 240:
            if select.select([master], [], [], 0.2)[0]:
                try:
                    data = os.read(master, 4096)
                except OSError:
                    break  # the child closed the pty
                if not data:
                    break
                text += data
            if not sent and b"anything else" in text and not termios.tcgetattr(master)[3] & termios.ICANON:
                os.write(master, b"i")  # a key, once the terminal is raw: the status line says the loop took it
                sent = True
            if sent and walking is None and b"walk vx=+0.10" in text:
                walking = time.monotonic()  # the loop took the key
            if walking is not None and not signalled and time.monotonic() - walking > 3.0:  # and has scanned a while
                os.kill(pid, signal.SIGHUP)
                signalled = True
    finally:
        if not signalled:
            os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
        os.close(master)
    shown = text.decode(errors="replace")
    assert signalled, shown[-3000:]
    assert os.waitstatus_to_exitcode(status) == 129, shown[-3000:]
    assert "Traceback" not in shown and "spider teleop: interrupted by SIGHUP" in shown
    metrics = _metrics(out / "metrics.json")
    # 3 s of walking: 150 ticks on a quiet machine; a loaded one holds the wall clock with fewer (realtime pace)
    assert metrics["interrupted"] == "SIGHUP" and metrics["ticks"] > 25 and metrics["scans"] > 1 and (out / "map.yaml").is_file()


@pytest.fixture(scope="module")
def intel_map(tmp_path_factory) -> Path:
    """`spider slam` on the Intel log, stopped by SIGTERM after 300 scans: its outputs (a map of what it saw)."""
    out = tmp_path_factory.mktemp("slam") / "intel"
    cmd = Command("slam", str(INTEL), "--out", str(out))
    cmd.wait_for(r"\b([3-9]\d\d|\d{4,})/\d+ \[")
    assert cmd.stop(signal.SIGTERM) == 143
    assert_one_clean_line(cmd, "slam", signal.SIGTERM)
    return out


def test_spider_slam_on_sigterm_finishes_the_map_of_the_scans_so_far(intel_map):
    metrics = _metrics(intel_map / "metrics.json")
    assert metrics["interrupted"] == "SIGTERM" and 300 <= metrics["scans"] < 13631
    poses = [ln for ln in (intel_map / "trajectory.tum").read_text().splitlines() if not ln.startswith("#")]
    assert len(poses) == metrics["scans"]
    assert (intel_map / "map.yaml").is_file() and (intel_map / "map.pgm").is_file() and (intel_map / "config.json").is_file()


def test_spider_localize_on_sigterm_writes_the_trajectory_so_far(intel_map, tmp_path):
    out = tmp_path / "loc"
    cmd = Command("localize", str(INTEL), "--map", str(intel_map / "map.yaml"), "--out", str(out))
    cmd.wait_for(r"\b([5-9]\d|\d{3,})/\d+ \[")
    assert cmd.stop(signal.SIGTERM) == 143
    assert_one_clean_line(cmd, "localize", signal.SIGTERM)
    metrics = _metrics(out / "metrics.json")
    assert metrics["interrupted"] == "SIGTERM" and 50 <= metrics["scans"] < 13631
    poses = [ln for ln in (out / "trajectory.tum").read_text().splitlines() if not ln.startswith("#")]
    assert len(poses) == metrics["scans"] and (out / "config.json").is_file()


def test_spider_eval_on_sigterm_shuts_ray_down_writes_the_summary_and_exits_143(tmp_path):
    import psutil

    out = tmp_path / "eval"
    cmd = Command("eval", "--worlds", "room", "--goals", "2", "--no-explore", "--num-cpus", "1", "--out", str(out))
    cmd.wait_for(r"scenarios:\s+0%")  # Ray is up, the scenario submitted
    children = psutil.Process(cmd.proc.pid).children(recursive=True)
    assert children  # Ray's processes (gcs server, raylet, the worker)
    assert cmd.stop(signal.SIGTERM) == 143
    assert_one_clean_line(cmd, "eval", signal.SIGTERM)
    _, alive = psutil.wait_procs(children, timeout=30)
    assert [p for p in alive if p.status() != psutil.STATUS_ZOMBIE] == []  # no Ray process left behind
    summary = _metrics(out / "summary.json")
    assert summary["interrupted"] == "SIGTERM" and summary["goals"] == 0
    assert (out / "goals.csv").read_text().startswith("world,seed,goal")


@pytest.fixture
def stop_signals_not_ignored():
    """SIGINT, SIGTERM, SIGHUP at Python's defaults for an in-process test, whatever this pytest inherited (a shell's
    `cmd &` starts it with SIGINT ignored, `nohup` with SIGHUP ignored; stop_signals rightly leaves those alone)."""
    defaults = {signal.SIGINT: signal.default_int_handler, signal.SIGTERM: signal.SIG_DFL, signal.SIGHUP: signal.SIG_DFL}
    before = {sig: signal.signal(sig, handler) for sig, handler in defaults.items()}
    yield
    for sig, handler in before.items():
        signal.signal(sig, handler)


def _signal_self(sig: int) -> None:
    """Deliver ``sig`` to this process and give the main thread the chance to run its handler."""
    os.kill(os.getpid(), sig)
    for _ in range(100):
        time.sleep(0.01)


def test_in_a_deferred_block_the_first_signal_is_recorded_and_a_second_raises(stop_signals_not_ignored):
    from spider.robot.lifecycle import Interrupted, deferred, stop_exit_code, stop_signal, stop_signals

    before = signal.getsignal(signal.SIGTERM)
    with stop_signals():
        with deferred():
            _signal_self(signal.SIGTERM)  # recorded, the work goes on
            assert stop_signal() == "SIGTERM" and stop_exit_code() == 143
            with pytest.raises(Interrupted) as info:
                _signal_self(signal.SIGHUP)  # a second one means it
        assert info.value.name == "SIGHUP" and stop_signal() == "SIGTERM"  # the first one names the exit
    assert signal.getsignal(signal.SIGTERM) == before and stop_signal() is None


def test_outside_a_deferred_block_a_signal_raises_and_a_power_down_is_never_cut(stop_signals_not_ignored):
    from spider.robot.lifecycle import Interrupted, deferred, stop_signals

    with stop_signals():
        with pytest.raises(Interrupted) as info:
            _signal_self(signal.SIGINT)
        assert info.value.exit_code == 130 and isinstance(info.value, KeyboardInterrupt)  # handled as Ctrl-C
        with deferred(insistent_raises=False):
            _signal_self(signal.SIGTERM)
            _signal_self(signal.SIGTERM)  # neither raises inside a power-down


def test_a_signal_the_parent_ignored_stays_ignored(stop_signals_not_ignored):
    from spider.robot.lifecycle import stop_signals

    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as `nohup` starts a command
    try:
        with stop_signals():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
    finally:
        signal.signal(signal.SIGHUP, previous)
