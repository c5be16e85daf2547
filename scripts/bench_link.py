#!/usr/bin/env python3
"""Benchmark of the robot link on loopback; prints one JSON object (progress on stderr).

- command_to_servo_ms: station sends a setpoint -> the real adafruit_pca9685 driver has written it
  to the PCA9685 registers (register-level fake I2C bus) behind `LinkServer` + `RealRobot`.
- scan_ms: an RPLidar revolution (pty emulator, real adafruit_rplidar, 5.5 Hz) -> whole on the
  station: "link" from the first chunk sent, "end_to_end" from the revolution's last sample
  (its stamp + largest offset; the robot clock is this machine's monotonic clock).
- datagrams_per_s: highest rate (tried in steps) at which a receiver process verifies every signed
  datagram with none lost, for setpoint-sized and scan-chunk-sized datagrams.
Needed: 50 Hz commands + 5.5 Hz scans (6 chunks) + 20 Hz status + 5 Hz heartbeats ~ 110 datagrams/s.

    .venv/bin/python scripts/bench_link.py [--seconds 10] [--quick]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np


from spider.robot.description import load_description, neutral_joints
from spider.link.protocol import MsgType, Signer, Verifier
from spider.link.scan_chunks import scan_to_chunks
from spider.link.server import LinkServer
from spider.link.station import StationRobot
from spider.robot.hal import LidarScan
from spider_real.robot import RealRobot
from spider_real.emulators.pca9685_bus import FakeI2CBus
from spider_real.emulators.rplidar_emulator import PtySerial, RPLidarEmulator

KEY = bytes(range(7, 39))


def stats_ms(values) -> dict:
    v = np.asarray(values, dtype=float) * 1e3
    if not len(v):
        return {"n": 0}
    return {"n": int(len(v)), "median": round(float(np.median(v)), 3), "p99": round(float(np.percentile(v, 99)), 3),
            "max": round(float(v.max()), 3)}


def bench_commands_and_scans(seconds: float) -> dict:
    desc = load_description()
    emulator = RPLidarEmulator(rate_hz=5.5)
    robot = RealRobot(desc, i2c=FakeI2CBus(), lidar_port=emulator.port, serial_factory=PtySerial,
                      lidar_timeout_s=0.5, ramp_stagger_s=0.0)
    server = LinkServer(robot, KEY, backend_name="real (fake bus, emulated lidar)")
    thread = threading.Thread(target=server.serve, daemon=True)
    thread.start()
    station = StationRobot(f"udp://127.0.0.1:{server.address[1]}", key=KEY)
    station.set_servo_power(True)
    time.sleep(0.1)
    q0 = neutral_joints(desc)
    sent: dict[int, float] = {}
    scans: list[tuple[float, LidarScan]] = []
    t0 = time.monotonic()
    k = 0
    while time.monotonic() - t0 < seconds:
        q = q0.copy()
        q[:, 0] += 0.2 * np.sin(0.2 * k)  # every coxa moves: 8+ channel writes per command
        station.command_joints(q)
        sent[station.signer.seq] = time.monotonic()
        for s in station.scans():
            scans.append((time.monotonic(), s))
        k += 1
        station.sleep_until(t0 + k * 0.02)
    time.sleep(0.2)
    for s in station.scans():
        scans.append((time.monotonic(), s))
    applied = [(seq, stamp, at) for seq, stamp, at in server.applied if seq in sent]
    status = station.status()
    station.close()
    server.stop()
    thread.join(timeout=2)
    server.close()
    robot.close()
    emulator.close()
    return {
        "commands_sent": len(sent), "commands_applied": len(applied),
        "command_to_servo_ms": stats_ms([at - stamp for _, stamp, at in applied]),
        "scans_received": len(scans), "scans_incomplete": status["scans_incomplete"],
        "scan_ms": {"link": stats_ms(list(station.scan_latencies)), "end_to_end": stats_ms(list(station.scan_ages))},
        "robot_rx": status["rx"], "lidar_recoveries": status.get("lidar_recoveries", {}),
    }


def _receiver(conn, ready) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.5)
    ready.send(sock.getsockname()[1])
    while True:
        n_expected = conn.recv()
        if n_expected is None:
            return
        verifier = Verifier(KEY)
        while True:
            try:
                verifier.accept(sock.recv(65536))
            except socket.timeout:
                break
        conn.send(verifier.counters["accepted"])


def bench_throughput(step_s: float) -> dict:
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    ready_parent, ready_child = ctx.Pipe()
    proc = ctx.Process(target=_receiver, args=(child, ready_child), daemon=True)
    proc.start()
    port = ready_parent.recv()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect(("127.0.0.1", port))
    q = neutral_joints(load_description()).astype("<f8").tobytes()
    scan = LidarScan(0.0, np.linspace(0, 6.28, 360), np.ones(360), np.zeros(360), np.zeros(360, np.uint8))
    kinds = {"setpoint": (MsgType.SETPOINT, {"p": True, "q": q}), "scan_chunk": (MsgType.SCAN, scan_to_chunks(scan, 1)[0])}
    out = {}
    for name, (kind, body) in kinds.items():
        signer = Signer(KEY)
        best, size = 0, len(signer.pack(kind, body))
        for rate in (500, 1000, 2000, 5000, 10000, 20000, 40000):
            parent.send(rate)
            n = int(rate * step_s)
            t0 = time.monotonic()
            for i in range(n):
                sock.send(signer.pack(kind, body))
                lag = t0 + (i + 1) / rate - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
            achieved = n / (time.monotonic() - t0)
            got = parent.recv()
            print(f"bench_link: {name} {rate}/s: sent {n} ({achieved:.0f}/s), verified {got}", file=sys.stderr)
            if got < n or achieved < 0.95 * rate:
                break
            best = rate
        out[name] = {"bytes": size, "lossless_per_s": best}
    parent.send(None)
    proc.join(timeout=5)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="duration of the 50 Hz command run [s]")
    parser.add_argument("--quick", action="store_true", help="short run (3 s, 0.5 s per throughput step)")
    args = parser.parse_args()
    seconds = 3.0 if args.quick else args.seconds
    print(f"bench_link: {seconds:g} s of 50 Hz commands with 5.5 Hz scans on loopback", file=sys.stderr)
    result = {"benchmark": "link", "loopback": True, **bench_commands_and_scans(seconds)}
    result["datagrams_per_s"] = bench_throughput(0.5 if args.quick else 1.0)
    needed = 50 + 5.5 * 6 + 20 + 5
    result["needed_datagrams_per_s"] = needed
    result["margin"] = round(min(v["lossless_per_s"] for v in result["datagrams_per_s"].values()) / needed, 1)
    result["goal_p99_command_ms"] = 5.0
    result["goal_met"] = bool(result["command_to_servo_ms"].get("p99", 1e9) < 5.0 and result["margin"] >= 10)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
