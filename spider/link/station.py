"""The station side of the link: ``StationRobot``, the ``udp://HOST:PORT`` backend of spider.robot.hal.Robot.

Joint targets and servo power go out as one absolute setpoint per call (latest wins on the robot);
scans come back in chunks and are reassembled whole; the robot's status (20 Hz) carries its clock.
``now()`` is the robot's clock estimated here: local monotonic time plus the largest
(robot time - local receive time) seen in the last second (the least-delayed sample).

Link loss: ``link_ok`` is False once no valid datagram arrived for ``link_timeout_s``; from then on
``sleep_until`` and ``scans`` raise BackendError (the robot holds after 0.5 s and powers down
after 2 s on its own); ``command_joints`` and ``set_servo_power`` keep sending, so the link can
come back and ``close()`` can always send power off. ``status()`` returns the robot's last status
with the local link counters.

Lidar mode: ``set_lidar_mode`` checks what it can here (finite numbers, the sector's width, a rate
on a robot that reports a fixed rate: ConfigError, nothing sent), then sends a numbered LIDAR_MODE
request and returns at once (the control loop never waits on the link); the heartbeat thread
resends it until the robot's status reports it handled. ``lidar_mode()`` is what the robot
reports; a request the robot refused is in ``status()["lidar_mode_error"]``.
"""

from __future__ import annotations

import socket
import threading
import time
from collections import deque

import numpy as np

from spider.robot.description import RobotDescription, load_description
from spider.errors import BackendError, ConfigError
from spider.robot.hal import LidarModeInfo, LidarScan
from spider.robot.lidar_mode import check_sector
from spider.link.address import parse_udp_url
from spider.link.keys import fingerprint, load_key
from spider.link.protocol import Message, MsgType, Signer, Verifier, description_fingerprint, lidar_mode_body
from spider.link.scan_chunks import ScanAssembler
from spider.robot.servo import validate_joint_targets


def parse_url(url: str) -> tuple[str, int]:
    """udp://HOST:PORT -> (host, port), checked as every address of the CLI is (spider/link/address.py)."""
    return parse_udp_url(url)


class StationRobot:
    """The robot over the link. ``open_robot("udp://robot.local:7770", key_file=...)``.

    Args:
        url: udp://HOST:PORT of ``spider serve``.
        key: the shared key (bytes); default read from ``key_file`` (default location if None), which must
            exist: the station never makes a key (``spider pair`` does), a mistyped path is an error.
        description: the robot description (default models/spider.yaml; must match the robot's).
        link_timeout_s: silence after which the link counts as lost.
        connect_timeout_s: how long the constructor waits for the robot's first status.
        heartbeat_hz: station heartbeats (let the robot know where to send scans and status).
    """

    def __init__(self, url: str, *, key: bytes | None = None, key_file: str | None = None,
                 description: RobotDescription | None = None, link_timeout_s: float = 1.0,
                 connect_timeout_s: float = 5.0, heartbeat_hz: float = 5.0, max_clock_skew_s: float = 60.0):
        self.url = url
        self.address = parse_url(url)
        self.description = description if description is not None else load_description()
        self.key = key if key is not None else load_key(key_file, create=False)  # a new key could never match the robot's
        self.link_timeout_s = link_timeout_s
        self.signer, self.verifier = Signer(self.key), Verifier(self.key, max_clock_skew_s=max_clock_skew_s)
        self.assembler = ScanAssembler()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.connect(self.address)  # datagrams from anyone else never reach us
        self.sock.settimeout(0.05)
        self.power = False
        self._q: np.ndarray | None = None
        self._lock = threading.Lock()
        self._scans: deque[LidarScan] = deque(maxlen=64)
        self.scan_latencies: deque[float] = deque(maxlen=10_000)  # first chunk sent -> scan whole [s], one machine only
        self.scan_ages: deque[float] = deque(maxlen=10_000)  # last sample -> scan whole [s], one machine, real backend only
        self._scan_first_stamp: dict[int, float] = {}
        self._status: dict = {}
        self._offsets: deque[tuple[float, float]] = deque()
        self._last_rx: float | None = None
        self._last_now = -np.inf
        self.send_errors = 0
        self._mode_n = int(time.time() * 1e3)  # number of the last LIDAR_MODE request (ms: a restarted station counts on)
        self._mode_pending: dict | None = None  # its body, resent until the robot's status reports it handled
        self._closed = threading.Event()
        self._rx = threading.Thread(target=self._receive, name="station-rx", daemon=True)
        self._hb = threading.Thread(target=self._heartbeat, args=(1.0 / heartbeat_hz,), name="station-hb", daemon=True)
        self._rx.start()
        self._hb.start()
        deadline = time.monotonic() + connect_timeout_s
        while self._last_rx is None or not self._status:
            if time.monotonic() > deadline:
                counts = dict(self.verifier.counters)
                self.close(send_power_off=False)
                raise BackendError(
                    f"no valid status from the robot at {url} within {connect_timeout_s} s (key {fingerprint(self.key)}, "
                    f"dropped here: {counts or 'nothing received'}): is `spider serve` running there, and do both ends "
                    "use the same key file (docs/robot.md, pairing)?")
            time.sleep(0.01)
        mine, theirs = description_fingerprint(self.description), self._status.get("desc")
        if theirs != mine:
            self.close(send_power_off=False)
            raise BackendError(
                f"the robot at {url} runs another robot description (geometry/limits {theirs}, here {mine}): "
                "use the same models/spider.yaml on both ends (trims and board clocks may differ)")

    # link state --------------------------------------------------------------------------
    @property
    def link_ok(self) -> bool:
        return self._last_rx is not None and time.monotonic() - self._last_rx < self.link_timeout_s

    def _check_link(self) -> None:
        if not self.link_ok:
            age = time.monotonic() - self._last_rx if self._last_rx is not None else float("inf")
            raise BackendError(
                f"link to the robot at {self.url} lost: nothing valid for {age:.1f} s (timeout {self.link_timeout_s} s); "
                "the robot holds after 0.5 s and powers its servos down after 2 s")

    def status(self) -> dict:
        """The robot's last status (see LinkServer.status) plus this end's link counters."""
        with self._lock:
            s = dict(self._status)
        s.update(link_ok=self.link_ok, station_rx=dict(self.verifier.counters),
                 scans_incomplete=self.assembler.incomplete_dropped, station_send_errors=self.send_errors)
        return s

    # the contract ------------------------------------------------------------------------
    def now(self) -> float:
        mono = time.monotonic()
        with self._lock:
            offset = max(o for _, o in self._offsets) if self._offsets else 0.0
            self._last_now = max(self._last_now, mono + offset)  # never runs backwards
            return self._last_now

    def sleep_until(self, t: float) -> None:
        while True:
            self._check_link()
            remaining = t - self.now()
            if remaining <= 0:
                return
            time.sleep(min(remaining, 0.002))

    def set_servo_power(self, on: bool) -> None:
        self.power = bool(on)
        self._send_setpoint()

    def command_joints(self, q: np.ndarray) -> None:
        """Validated here (JointTargetError, nothing sent), clamped to the limits, sent as a setpoint."""
        arr = validate_joint_targets(q)
        self._q = np.clip(arr, self.description.joint_lower_rad, self.description.joint_upper_rad)
        self._send_setpoint()

    def scans(self) -> list[LidarScan]:
        self._check_link()
        with self._lock:
            out = list(self._scans)
            self._scans.clear()
        return out

    def set_lidar_mode(self, rate_hz: float | None, sector: tuple[float, float] | None) -> LidarModeInfo:
        """Ask the robot for a lidar mode (see spider.robot.hal.LidarModeControl); returns the mode asked
        for at once, the robot confirms it in its status (``lidar_mode()``)."""
        sector = check_sector(sector)
        current = self.lidar_mode()
        if rate_hz is not None:
            rate = float(rate_hz) if isinstance(rate_hz, (int, float)) else float("nan")
            if not np.isfinite(rate) or rate <= 0:
                raise ConfigError(f"lidar rate_hz: need a finite positive number of revolutions per second, got {rate_hz!r}")
            if self._status.get("lidar_mode") is not None and not current.adjustable:
                raise ConfigError(f"lidar rate: the robot's lidar rate is fixed ({current.note}); only the sector can be set")
        with self._lock:
            self._mode_n += 1
            self._mode_pending = lidar_mode_body(self._mode_n, rate_hz, sector)
            body = self._mode_pending
        self._send(MsgType.LIDAR_MODE, body)
        rate_now = current.rate_hz if rate_hz is None else float(rate_hz)
        return LidarModeInfo(rate_now, sector, current.samples_per_rev, current.adjustable,
                             f"requested over the link (request {body['n']}); the robot's status confirms it")

    def lidar_mode(self) -> LidarModeInfo:
        """The mode the robot reported in its last status."""
        with self._lock:
            m = self._status.get("lidar_mode")
        if not isinstance(m, dict):
            return LidarModeInfo(0.0, None, 0, False, "the robot reports no lidar mode")
        sector = m.get("sector")
        return LidarModeInfo(float(m.get("rate_hz", 0.0)), None if sector is None else (float(sector[0]), float(sector[1])),
                             int(m.get("samples_per_rev", 0)), bool(m.get("adjustable", False)), str(m.get("note", "")))

    @property
    def lidar_mode_pending(self) -> bool:
        """A LIDAR_MODE request the robot has not reported handled yet."""
        return self._mode_pending is not None

    def close(self, send_power_off: bool = True) -> None:
        """Power off (three fresh setpoints, for a lossy link), then stop the threads."""
        if self._closed.is_set():
            return
        if send_power_off:
            self.power = False
            for _ in range(3):
                self._send_setpoint()
                time.sleep(0.005)
        self._closed.set()
        self._rx.join(timeout=1.0)
        self._hb.join(timeout=1.0)
        self.sock.close()

    # io ----------------------------------------------------------------------------------
    def _send(self, kind: MsgType, body: dict) -> None:
        try:
            self.sock.send(self.signer.pack(kind, body))
        except OSError:  # ICMP unreachable, no route: the link-loss timeout reports it
            self.send_errors += 1

    def _send_setpoint(self) -> None:
        q = None if self._q is None else self._q.astype("<f8").tobytes()
        self._send(MsgType.SETPOINT, {"p": self.power, "q": q})

    def _heartbeat(self, period_s: float) -> None:
        while not self._closed.wait(period_s if self._last_rx is not None else 0.1):
            self._send(MsgType.HEARTBEAT, {})
            pending = self._mode_pending
            if pending is not None:  # lost on the way, or not reported yet: the robot applies a number once
                self._send(MsgType.LIDAR_MODE, pending)

    def _receive(self) -> None:
        while not self._closed.is_set():
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                continue
            except OSError:  # connection refused (nobody listening yet) or closed
                if self._closed.wait(0.05):
                    return
                continue
            received = time.monotonic()
            msg = self.verifier.accept(data)
            if msg is not None:
                self._dispatch(msg, received)

    def _dispatch(self, msg: Message, received: float) -> None:
        if msg.type == MsgType.STATUS:
            t = msg.body.get("t")
            if not isinstance(t, float) or not np.isfinite(t):
                self.verifier.drop("bad_body")
                return
            with self._lock:
                self._status = msg.body
                n = msg.body.get("lidar_mode_n")
                if self._mode_pending is not None and isinstance(n, int) and n >= self._mode_pending["n"]:
                    self._mode_pending = None
                self._offsets.append((received, t - received))
                while self._offsets[0][0] < received - 1.0:  # keep the last second
                    self._offsets.popleft()
        elif msg.type == MsgType.SCAN:
            try:
                sid = int(msg.body.get("id", -1))
                self._scan_first_stamp.setdefault(sid, msg.stamp)
                scan = self.assembler.add(msg.body)
            except (ValueError, TypeError):
                self.verifier.drop("bad_body")
                return
            if scan is not None:
                done = time.monotonic()
                self.scan_latencies.append(done - self._scan_first_stamp.pop(sid, msg.stamp))
                self.scan_ages.append(done - scan.stamp - float(np.max(scan.offsets, initial=0.0)))
                for old in [k for k in self._scan_first_stamp if k < sid - 8]:
                    del self._scan_first_stamp[old]
                with self._lock:
                    self._scans.append(scan)
        else:
            self.verifier.drop("bad_type")
            return
        self._last_rx = received
