"""The station in-process on a free port, and a headless Debian Chromium (station tests and scripts/bench_station.py).

The station runs as `spider station` builds it (spider.cli.station.build): the loop in a
thread, the web server in another. A ``Probe`` attached to the state stream runs inside the loop's
tick and keeps the sim's ground truth (body pose, feet) and the commanded joints, so tests measure
what the twin really did, not what the page shows.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from pathlib import Path

import numpy as np

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--no-first-run", "--disable-quic"]


def rotation(quat_wxyz):
    w, x, y, z = quat_wxyz
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


class Probe:
    """Inline observer (loop thread): sim truth and joint targets of every tick."""

    def __init__(self, robot) -> None:
        self.robot = robot
        self.lock = threading.Lock()
        self.t, self.pose, self.z, self.q_max_violation = [], [], [], 0.0
        self.feet_body = None
        self.lower, self.upper = robot.description.joint_lower_rad, robot.description.joint_upper_rad
        self.sent_max_violation = 0.0

    def publish(self, snap) -> None:
        r = self.robot
        with self.lock:
            self.t.append(snap.t)
            if not hasattr(r, "true_pose"):  # over the link: the served sim's truth rides in its status
                truth = r.status().get("truth")
                if truth is not None:
                    self.pose.append(np.asarray(truth[:3], dtype=float))
                    self.z.append(float("nan"))
            else:
                self.pose.append(np.asarray(r.true_pose()))
                pos, quat = r.true_pose_3d()
                self.z.append(float(pos[2]))
                self.feet_body = (rotation(quat).T @ (r.foot_sites() - pos).T).T
                held = r.servo.ticks_to_joints(r.servo.last_ticks) if r.servo.last_ticks is not None else None
                if held is not None:  # what the servos were really told (after the servo layer)
                    v = max(float(np.max(held - self.upper)), float(np.max(self.lower - held)), 0.0)
                    self.sent_max_violation = max(self.sent_max_violation, v)

    def close(self) -> None:
        pass

    def latest(self):
        with self.lock:
            return self.t[-1], self.pose[-1].copy(), self.z[-1]

    def wait_sim(self, seconds: float, timeout_s: float = 60.0) -> None:
        """Wait until the robot's clock advanced by ``seconds``."""
        t0 = self.latest()[0]
        end = time.monotonic() + timeout_s
        while self.latest()[0] - t0 < seconds:
            if time.monotonic() > end:
                raise TimeoutError(f"sim time did not advance {seconds} s in {timeout_s} s")
            time.sleep(0.02)


@contextlib.contextmanager
def running_station(tmp_path, **build_options):
    """(station, session, probe, base_url_with_token) with the loop and server running; all stopped after."""
    from spider.cli.station import build, finish
    from spider.station.server import ServerThread

    session, station = build(out=tmp_path / "run", **build_options)
    probe = session.stream.attach(Probe(session.robot))
    server = ServerThread(station.app).start()
    loop = threading.Thread(target=run_loop, args=(session,), name="loop", daemon=True)
    loop.start()
    try:
        probe_wait(probe)
        yield station, session, probe, f"http://127.0.0.1:{server.port}"
    finally:
        station.panel.done = True  # the loop ends as `spider station --duration` ends it
        loop.join(timeout=20)
        server.stop()
        finish(session, write_outputs=False)


def run_loop(session) -> None:
    """The loop's thread, as `spider station` runs it: at real-time priority when allowed."""
    from spider.session.realtime import realtime_priority

    with realtime_priority() as got:
        session.extra_config["loop_thread"] = got
        session.run()


def probe_wait(probe, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while not probe.t:
        if time.monotonic() > end:
            raise TimeoutError("the loop did not start")
        time.sleep(0.02)


BROWSER_FIFO = 1  # the browser at the priority of the station's own non-loop threads (spider/session/realtime.py)
BROWSER_NICE = -5  # without the permission for SCHED_FIFO: a higher share at least


def _descendants(root: int) -> list[int]:
    """Process ids below ``root`` (from /proc: Linux), the browser and its renderers."""
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                ppid = int(open(f"/proc/{d}/stat").read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d))
    out, todo = [], [root]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def boost_browser() -> int:
    """Run this process's browser processes at SCHED_FIFO ``BROWSER_FIFO`` (else nice ``BROWSER_NICE``); returns how many.

    The station's loop runs at SCHED_FIFO 10 and its other threads (server, SLAM, navigator) at
    SCHED_FIFO 1. A browser on the same machine at normal priority waits behind them: measured at
    load 20-27 over 25 s of turning, its 10 Hz heartbeat reached the server at 6.8 Hz with gaps up to
    0.67 s, and the watchdog (rightly) stopped the robot; at SCHED_FIFO 1 the largest gap was 0.19 s.
    The tests are about the page, not about that contention (docs/station.md says what a person
    does: the same `chrt -f 1`, or the browser on another machine). New renderers fork from the
    boosted zygote and inherit it; call again after opening pages. Needs root or CAP_SYS_NICE."""
    if not hasattr(os, "sched_setscheduler") or not Path("/proc").is_dir():
        return 0
    n = 0
    for pid in _descendants(os.getpid()):
        try:
            with open(f"/proc/{pid}/comm") as f:
                if "chrom" not in f.read():
                    continue
            if os.sched_getscheduler(pid) != os.SCHED_FIFO:
                try:
                    os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(BROWSER_FIFO))
                except PermissionError:
                    if os.getpriority(os.PRIO_PROCESS, pid) > BROWSER_NICE:
                        os.setpriority(os.PRIO_PROCESS, pid, BROWSER_NICE)
            n += 1
        except OSError:
            continue
    return n


@contextlib.contextmanager
def browser():
    """A Playwright Chromium (Debian's), at the priority ``boost_browser`` gives it; Playwright gives every launch a
    fresh temporary profile."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
        boost_browser()
        try:
            yield b
        finally:
            b.close()


def open_panel(b, base: str, token: str, width: int = 1280, height: int = 720):
    """A new page (own cookie jar) on the panel, logged in with the token, connected (a laptop's 1280x720 by default)."""
    ctx = b.new_context(viewport={"width": width, "height": height})
    page = ctx.new_page()
    boost_browser()  # its renderer
    page.goto(f"{base}/?token={token}")
    page.wait_for_function("window.station && station.last.state && station.hello", timeout=30000)
    boost_browser()
    return page
