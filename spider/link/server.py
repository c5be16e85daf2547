"""The robot side of the link (``spider serve``): one loop that owns the backend.

Per tick (50 Hz): wait on the socket until the tick's wall time (forwarding lidar scans every
5 ms meanwhile), applying the newest valid setpoint the moment it arrives (latest wins: the verifier only accepts strictly newer datagrams,
so the last one of a burst is the newest); then ``robot.sleep_until`` the tick's robot time (the
sim steps physics to it: sim time paced by the wall clock; the real robot returns at once), the
watchdog, scans out in chunks, status out. Only the paired station moves the robot: every datagram
is checked (protocol.Verifier); a setpoint whose joints are NaN or beyond the joint limits by more
than ``range_margin_rad`` is dropped too (within the margin the servo layer clamps, as in-process).
A LIDAR_MODE request (rate, sector) goes to the backend's ``set_lidar_mode`` at once: a malformed
or non-finite one is dropped (bad_body / nan), one the backend refuses (out of the motor's range,
a fixed-rate A1) is dropped as out_of_range, and a backend without the capability counts
unsupported; the status reports the mode in force, the last request number handled and, if it
was refused, why. Requests are numbered, so the station's resends are applied once.
The peer is whoever sent the last authentic datagram.
"""

from __future__ import annotations

import math
import select
import socket
import threading
import time
from collections import deque
from typing import Any, Callable

import numpy as np

from spider.robot.hal import CONTROL_RATE_HZ, Robot
from spider.errors import ConfigError
from spider.link.protocol import MsgType, Signer, Verifier, description_fingerprint, parse_lidar_mode
from spider.link.scan_chunks import scan_to_chunks
from spider.link.watchdog import Watchdog, WatchdogConfig, rest_joints


class LinkServer:
    """Hosts ``robot`` on a UDP socket for one paired station.

    Args:
        robot: any spider.robot.hal.Robot (RealRobot on the Pi, SimRobot for tests and demos).
        key: the shared link key (spider.link.keys.load_key).
        bind: (host, port) to listen on; port 0 picks a free one (see ``address``).
        watchdog: hold / power-down timing.
        rate_hz, status_hz: tick rate, status message rate.
        range_margin_rad: how far beyond the joint limits a setpoint may go before it is dropped.
        truth: sim-only ground truth pose (x, y, yaw) reported in status for evaluation; default the
            backend's ``true_pose`` if it has one.
    """

    def __init__(self, robot: Robot, key: bytes, bind: tuple[str, int] = ("127.0.0.1", 0), *,
                 watchdog: WatchdogConfig | None = None, rate_hz: float = CONTROL_RATE_HZ, status_hz: float = 20.0,
                 range_margin_rad: float = 0.1, max_clock_skew_s: float = 60.0,
                 truth: Callable[[], Any] | None = None, backend_name: str = ""):
        self.robot, self.backend_name = robot, backend_name
        desc = robot.description
        self.lower, self.upper = desc.joint_lower_rad - range_margin_rad, desc.joint_upper_rad + range_margin_rad
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.signer, self.verifier = Signer(key), Verifier(key, max_clock_skew_s=max_clock_skew_s)
        self.watchdog = Watchdog(watchdog)
        self.rest = rest_joints(desc, self.watchdog.config.rest_body_height_m)
        self.dt, self.status_every = 1.0 / rate_hz, max(1, round(rate_hz / status_hz))
        self.truth = truth if truth is not None else getattr(robot, "true_pose", None)
        self.description_id = description_fingerprint(desc)
        self.peer: tuple[str, int] | None = None
        self.powered = self.latched = False
        self.last_q: np.ndarray | None = None
        self._sit_from: np.ndarray | None = None
        self.applied: deque[tuple[int, float, float]] = deque(maxlen=100_000)  # (seq, sender stamp, applied at)
        self.commands_applied = self.ignored_latched = self.scans_sent = self.overruns = self.send_errors = 0
        self.last_heartbeat: float | None = None
        self.lidar_mode_n = -1  # last LIDAR_MODE request number handled (applied or refused)
        self.lidar_mode_error = ""  # why the last one was refused, "" if it was applied
        self._lidar_mode_seen: dict[int, int] = {}  # link id -> last request number handled
        self._scan_id = 0
        self.scan_poll_s = 0.005  # how often scans are looked for between ticks
        self._stop = threading.Event()

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self.sock.close()

    # the loop ----------------------------------------------------------------------------
    def serve(self, duration_s: float | None = None, should_stop: Callable[[], bool] | None = None) -> None:
        """Run until ``stop()``, ``should_stop()`` (asked once a tick) or ``duration_s`` of wall time. Does not close the robot."""
        robot, dt = self.robot, self.dt
        end = math.inf if duration_s is None else time.monotonic() + duration_s
        wall_next, robot_next, k = time.monotonic() + dt, robot.now() + dt, 0
        while not self._stop.is_set() and time.monotonic() < end and not (should_stop is not None and should_stop()):
            # an overrun as spider/runtime/loop.py and ROS's Rate.sleep count one: the wait for the tick is reached
            # after the tick is due; more than a period behind, the schedule starts again from now, so one
            # stall is one overrun, not one per tick run back to back to catch up
            if time.monotonic() > wall_next:
                self.overruns += 1
                if time.monotonic() > wall_next + dt:
                    wall_next, robot_next = time.monotonic(), robot.now()
            self._receive_until(wall_next)
            robot.sleep_until(robot_next)
            k += 1
            now = time.monotonic()
            wall_next, robot_next = wall_next + dt, robot_next + dt
            self._watchdog_tick(now)
            self._send_scans()
            if k % self.status_every == 0:
                self._send(MsgType.STATUS, self.status())

    def _receive_until(self, deadline: float) -> None:
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            ready, _, _ = select.select([self.sock], [], [], min(remaining, self.scan_poll_s))
            if not ready:
                self._send_scans()  # the real lidar's revolutions go out within scan_poll_s
                continue
            newest = None
            for _ in range(256):  # bounded: a flood of datagrams cannot starve the tick
                try:
                    data, addr = self.sock.recvfrom(65536)
                except ConnectionRefusedError:  # ICMP port unreachable from an old peer: reported once
                    continue
                except OSError:  # nothing more to read (BlockingIOError) or the socket is gone
                    break
                newest = self._handle(data, addr) or newest
            if newest is not None:
                self._apply(*newest)

    def _handle(self, data: bytes, addr: tuple[str, int]) -> tuple | None:
        msg = self.verifier.accept(data)
        if msg is None:
            return None
        self.peer = addr
        if msg.type == MsgType.HEARTBEAT:
            self.last_heartbeat = time.monotonic()
            return None
        if msg.type == MsgType.LIDAR_MODE:
            self._lidar_mode(msg.link_id, msg.body)
            return None
        if msg.type != MsgType.SETPOINT:
            self.verifier.drop("bad_type")
            return None
        p, q = msg.body.get("p"), msg.body.get("q")
        if not isinstance(p, bool) or not (q is None or (isinstance(q, bytes) and len(q) == 8 * 24)):
            self.verifier.drop("bad_body")
            return None
        if q is not None:
            q = np.frombuffer(q, "<f8").reshape(8, 3).copy()
            if not np.all(np.isfinite(q)):
                self.verifier.drop("nan")
                return None
            if np.any((q < self.lower) | (q > self.upper)):
                self.verifier.drop("out_of_range")
                return None
        if self.latched and not p:  # re-arm even when a newer setpoint of the same burst wins
            self.latched = False
            self.watchdog.rearm(time.monotonic())
        return msg.seq, msg.stamp, p, q

    def _lidar_mode(self, link_id: int, body: dict) -> None:
        reason, request = parse_lidar_mode(body)
        if request is None:
            self.verifier.drop(reason)
            return
        n, rate_hz, sector = request
        if n <= self._lidar_mode_seen.get(link_id, -1):  # a resend of a request already handled
            return
        self._lidar_mode_seen[link_id] = self.lidar_mode_n = n
        setter = getattr(self.robot, "set_lidar_mode", None)
        if setter is None:
            self.verifier.drop("unsupported")
            self.lidar_mode_error = f"the {self.backend_name or 'robot'} backend has no lidar mode"
            return
        try:
            setter(rate_hz, sector)
        except ConfigError as exc:
            self.verifier.drop("out_of_range")
            self.lidar_mode_error = str(exc)[:160]  # the status must fit one datagram
            return
        self.lidar_mode_error = ""

    def _apply(self, seq: int, stamp: float, power: bool, q: np.ndarray | None) -> None:
        if self.latched:  # after a watchdog power-down: only "power off" re-arms (see _handle)
            self.ignored_latched += 1
            return
        if q is not None:
            self.robot.command_joints(q)
            self.last_q = q
        if power != self.powered:
            self.robot.set_servo_power(power)
            self.powered = power
        now = time.monotonic()  # after the robot calls: a power-on ramp takes a second on the real robot
        self.watchdog.command(now, self.powered)
        self.commands_applied += 1
        self.applied.append((seq, stamp, now))

    def _watchdog_tick(self, now: float) -> None:
        before = self.watchdog.state
        if before not in ("ok", "hold", "sitting"):
            return
        state = self.watchdog.update(now)
        if state == "sitting":
            if before != "sitting":
                self.latched = True
                self._sit_from = self.last_q if self.last_q is not None else self.rest
            f = self.watchdog.sit_fraction(now)
            self.robot.command_joints(self._sit_from + f * (self.rest - self._sit_from))
        if state == "off":
            if before == "sitting":
                self.robot.command_joints(self.rest)  # the sit-down ends exactly at the rest pose
            self.latched = True
            self.robot.set_servo_power(False)
            self.powered = False

    # out ---------------------------------------------------------------------------------
    def _send_scans(self) -> None:
        for scan in self.robot.scans():
            self._scan_id = (self._scan_id + 1) & 0xFFFFFFFF
            for chunk in scan_to_chunks(scan, self._scan_id):
                self._send(MsgType.SCAN, chunk)
            self.scans_sent += 1

    def _send(self, kind: MsgType, body: dict) -> None:
        if self.peer is None:
            return
        try:
            self.sock.sendto(self.signer.pack(kind, body), self.peer)
        except OSError:
            self.send_errors += 1

    def status(self) -> dict:
        """What the station sees of the robot (also the robot's heartbeat)."""
        body = {
            "t": float(self.robot.now()), "backend": self.backend_name, "desc": self.description_id, "power": self.powered,
            "latched": self.latched, "wd": self.watchdog.state, "trips": dict(self.watchdog.trips),
            "rx": dict(self.verifier.counters), "applied": self.commands_applied, "ignored_latched": self.ignored_latched,
            "cmd_seq": self.applied[-1][0] if self.applied else 0, "scans": self.scans_sent,
            "overruns": self.overruns, "send_errors": self.send_errors,
        }
        extra = getattr(self.robot, "status", None)
        if callable(extra):
            s = extra()
            body["lidar_recoveries"] = s.get("lidar_recoveries", {})
            body["lidar_rejected"] = s.get("lidar_rejected", {})
            body["clamp_events"] = s.get("clamp_events", 0)
        mode = getattr(self.robot, "lidar_mode", None)
        if callable(mode):
            body["lidar_mode"] = mode().as_dict()
        body["lidar_mode_n"], body["lidar_mode_error"] = self.lidar_mode_n, self.lidar_mode_error
        if self.truth is not None:
            body["truth"] = [float(v) for v in self.truth()]  # sim only: for evaluation, never for control
        return body
