#!/usr/bin/env python3
"""Station benchmark: click -> joint targets latency, three browsers for a minute, server CPU. Prints ONE JSON object.

    PYTHONPATH=. python scripts/bench_station.py [--seconds 60] [--clicks 100] [--no-link]

- click_to_joints_ms: a click on Forward in a real headless Chromium (pointer event on the button,
  a new speed each time) until the loop has sent joint targets for that command to the robot
  (robot.command_joints wrapped to note the wall time; both ends read the same wall clock). "sim":
  the twin in-process; "link": `spider serve --backend sim` on loopback, measured when the
  station's loop hands the targets to the link (the datagram's own loopback time, ~0.1 ms, is
  in bench_link.py).
- three_browsers: three pages connected for --seconds of wall time: tick overruns of the 50 Hz
  loop (a tick that reaches its wait after the next tick is due, as ROS's Rate.sleep() reports a
  missed cycle: spider/runtime/loop.py), how many of them worked longer than the period themselves (the
  others woke up late), the distribution of the ticks' work [ms] (wake-up to the next wait), the
  garbage-collector pauses, state and map frames per second received by each page.
- loop_thread: the scheduling the loop's thread got (SCHED_FIFO 10 when permitted, as `spider station`).
- server_cpu_pct_one_browser: CPU time of the web server's threads (uvicorn's event loop and its
  worker threads: every thread but the loop, SLAM and this script's) per wall second, one browser.
- twin_in_station: `spider station --shadow` on the sim, one browser, the robot walking forward
  (the page's latched Forward) for --twin-seconds of wall time: the shadow twin's own CPU (its
  thread's time: predictor, residual, alarm; spider/twin/shadow.py) per wall second, in % of one
  core (issue 22's budget: 15 %), with its dropped snapshots and the loop's overruns meanwhile.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spider_eval.station_harness import browser, open_panel, running_station  # noqa: E402


class CommandTimes:
    """Wraps the robot's command_joints: the wall time [s] at which the first joint targets of each
    new forward speed of the gait went to the robot (the sim's servo layer, or the link's datagram)."""

    def __init__(self, robot, gait) -> None:
        self.seen: dict[float, float] = {}
        inner = robot.command_joints

        def command_joints(q):
            inner(q)
            vx = round(float(gait.target_twist[0]), 2)
            if vx > 0:
                self.seen.setdefault(vx, time.time())

        robot.command_joints = command_joints


def thread_cpu_s(exclude: set[int]) -> float:
    """CPU seconds (user + system) of this process's threads not in ``exclude`` (native ids)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for task in os.listdir("/proc/self/task"):
        if int(task) in exclude:
            continue
        try:
            fields = open(f"/proc/self/task/{task}/stat").read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])
    return total / tick


def click_latencies(page, times: CommandTimes, clicks: int) -> list[float]:
    out = []
    for k in range(clicks):
        vx = (0.10, 0.12)[k % 2]  # on the speed slider's 0.01 steps
        times.seen.clear()
        sent = page.evaluate("""(vx) => { document.getElementById('speed').value = vx;
            const b = document.querySelector('[data-drive=forward]'), t = performance.timeOrigin + performance.now();
            b.dispatchEvent(new PointerEvent('pointerdown', {bubbles: true})); b.dispatchEvent(new PointerEvent('pointerup', {bubbles: true}));
            return t / 1000; }""", vx)
        end = time.monotonic() + 2.0
        while vx not in times.seen and time.monotonic() < end:
            time.sleep(0.002)
        if vx in times.seen:
            out.append(1000.0 * (times.seen.pop(vx) - sent))
        page.evaluate("document.getElementById('stop').click()")
        time.sleep(0.12)
    return out


class GcPauses:
    """Wall time of every garbage collection (gc.callbacks), any thread: a collection holds the GIL."""

    def __init__(self) -> None:
        import gc

        self.pauses: list[tuple[int, float]] = []  # (generation, seconds)
        self._t0: dict[int, float] = {}
        gc.callbacks.append(self._callback)

    def _callback(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t0[threading.get_ident()] = time.perf_counter()
        elif (t0 := self._t0.pop(threading.get_ident(), None)) is not None:
            self.pauses.append((int(info["generation"]), time.perf_counter() - t0))


def overruns(session) -> int:
    """Tick overruns of the loop so far (its snapshot status)."""
    return int(session.stream.latest.status["overruns"])


def stats(ms: list[float]) -> dict:
    a = np.asarray(ms)
    return {"n": int(a.size), "p50": round(float(np.percentile(a, 50)), 2), "p99": round(float(np.percentile(a, 99)), 2),
            "max": round(float(a.max()), 2)} if a.size else {"n": 0}


def bench_sim(args, tmp: Path) -> dict:
    out: dict = {}
    gc_pauses = GcPauses()
    with running_station(tmp / "sim") as (station, session, probe, base), browser() as b:
        times = CommandTimes(session.robot, session.gait)
        page = open_panel(b, base, station.token)
        time.sleep(3.0)
        out["loop_thread"] = session.extra_config.get("loop_thread")  # SCHED_FIFO when allowed (spider/session/realtime.py)
        print("bench_station: clicks (sim)", file=sys.stderr, flush=True)
        out["click_to_joints_ms_sim"] = stats(click_latencies(page, times, args.clicks))
        # CPU of the server with one browser (the robot standing; state, scans and map flowing)
        loop_tid = next(t.native_id for t in threading.enumerate() if t.name == "loop")
        exclude = {threading.main_thread().native_id, loop_tid, session.estimator.worker.thread.native_id}
        print("bench_station: server CPU, one browser", file=sys.stderr, flush=True)
        c0, w0, ov0 = thread_cpu_s(exclude), time.perf_counter(), overruns(session)
        time.sleep(args.cpu_seconds)
        out["server_cpu_pct_one_browser"] = round(100 * (thread_cpu_s(exclude) - c0) / (time.perf_counter() - w0), 2)
        out["overruns_one_browser"] = overruns(session) - ov0
        # three browsers
        pages = [page] + [open_panel(b, base, station.token) for _ in range(2)]
        time.sleep(2.0)
        print(f"bench_station: three browsers for {args.seconds} s", file=sys.stderr, flush=True)
        before = [p.evaluate("JSON.stringify(station.counts)") for p in pages]
        work = session.loop.record.tick_work_s
        ov0, ticks0, w0, n0, g0 = overruns(session), session.stream.latest.tick, time.perf_counter(), len(work), len(gc_pauses.pauses)
        load0 = os.getloadavg()[0]
        time.sleep(args.seconds)
        wall, ticks, ov = time.perf_counter() - w0, session.stream.latest.tick - ticks0, overruns(session) - ov0
        work_ms = 1000.0 * np.asarray(work[n0:n0 + ticks])
        gcs = gc_pauses.pauses[g0:]
        after = [p.evaluate("JSON.stringify(station.counts)") for p in pages]
        rates = []
        for a, z in zip(before, after):
            a, z = json.loads(a), json.loads(z)
            rates.append({k: round((z.get(k, 0) - a.get(k, 0)) / wall, 2) for k in ("state", "map", "scan", "debug")})
        period_ms = 1000.0 / session.loop.config.rate_hz
        out["three_browsers"] = {"wall_s": round(wall, 1), "ticks": ticks, "tick_overruns": ov,
                                 "ticks_working_longer_than_the_period": int(np.sum(work_ms > period_ms)),
                                 "loop_hz": round(ticks / wall, 2), "per_browser_hz": rates,
                                 "min_state_hz": min(r["state"] for r in rates), "min_map_hz": min(r["map"] for r in rates),
                                 "dropped_snapshots": {cid: c["dropped"] for cid, c in station.status()["clients"].items()},
                                 "tick_work_ms": {**stats(list(work_ms)), "p999": round(float(np.percentile(work_ms, 99.9)), 2)},
                                 "gc_collections": len(gcs), "gc_full_collections": sum(1 for g, _ in gcs if g == 2),
                                 "gc_max_pause_ms": round(1000 * max((d for _, d in gcs), default=0.0), 2),
                                 "load_avg_1min": [round(load0, 2), round(os.getloadavg()[0], 2)]}
    return out


def bench_twin_in_station(args, tmp: Path) -> dict:
    with running_station(tmp / "twin", shadow=True) as (station, session, probe, base), browser() as b:
        page = open_panel(b, base, station.token)
        time.sleep(3.0)
        twin = session.twin
        page.click("[data-drive=forward]")  # latched: the robot walks until Stop
        page.wait_for_function("station.last.state.panel.walking", timeout=10000)
        print(f"bench_station: the shadow twin, walking, {args.twin_seconds} s", file=sys.stderr, flush=True)
        c0, w0, ov0, d0, load0 = twin.cpu_s, time.perf_counter(), overruns(session), twin.dropped, os.getloadavg()[0]
        time.sleep(args.twin_seconds)
        wall = time.perf_counter() - w0
        out = {"wall_s": round(wall, 1), "twin_cpu_pct_of_a_core": round(100 * (twin.cpu_s - c0) / wall, 2),
               "twin_dropped": twin.dropped - d0, "tick_overruns": overruns(session) - ov0,
               "alarms": len(twin.metrics().get("alarms", [])), "load_avg_1min": [round(load0, 2), round(os.getloadavg()[0], 2)]}
        page.keyboard.press(" ")
        return {"twin_in_station": out}


def bench_link(args, tmp: Path) -> dict:
    from spider.link.keys import load_key

    key_file = tmp / "link.key"
    load_key(key_file)
    env = dict(os.environ, MUJOCO_GL="egl", BLINKA_SKIP_DEPENDENCY_CHECK="1")
    serve = subprocess.Popen([sys.executable, "-m", "spider.cli.main", "serve", "--backend", "sim", "--bind", "127.0.0.1:0", "--world", "room",
                              "--key", str(key_file), "--duration", "600"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        url = next(w for w in serve.stdout.readline().split() if w.startswith("udp://"))
        with running_station(tmp / "link", backend=url, key=str(key_file)) as (station, session, probe, base), browser() as b:
            times = CommandTimes(session.robot, session.gait)
            page = open_panel(b, base, station.token)
            time.sleep(3.0)
            print("bench_station: clicks (link)", file=sys.stderr, flush=True)
            return {"click_to_joints_ms_link": stats(click_latencies(page, times, args.clicks))}
    finally:
        serve.send_signal(signal.SIGTERM)
        serve.communicate(timeout=20)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="three browsers connected for this long [wall s] (default 60)")
    ap.add_argument("--cpu-seconds", type=float, default=20.0, help="server CPU window with one browser [wall s] (default 20)")
    ap.add_argument("--clicks", type=int, default=100, help="clicks per backend (default 100)")
    ap.add_argument("--no-link", action="store_true", help="skip the udp:// part")
    ap.add_argument("--twin-seconds", type=float, default=30.0, help="the shadow twin's CPU in the station, walking [wall s] (default 30)")
    ap.add_argument("--only-twin", action="store_true", help="only the shadow twin's part")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        result = {"host_cpus": os.cpu_count(), "load_avg_1min": round(os.getloadavg()[0], 2)}
        if not args.only_twin:
            result.update(bench_sim(args, Path(d)))
        result.update(bench_twin_in_station(args, Path(d)))
        if not args.no_link and not args.only_twin:
            result.update(bench_link(args, Path(d)))
        result["load_avg_1min_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
