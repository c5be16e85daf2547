"""A pseudo-terminal RPLidar A1 that speaks the real serial protocol, for adafruit_rplidar.

The emulator holds the pty's master end; the library opens the slave by path. It parses requests
(``A5 cmd`` plus ``size payload checksum`` for commands with bit 7 set, e.g. SET_MOTOR_PWM 0xF0),
answers GET_INFO (20 bytes) and GET_HEALTH (3 bytes) with their descriptors, and after SCAN streams
5-byte nodes at ``rate_hz`` revolutions per second for a rectangular room until STOP or RESET.
It samples at a fixed rate (``rate_hz * samples_per_rev`` samples/s, as an RPLidar does), so a
motor speed change changes the samples per revolution (from the next revolution on). ``model`` is
the GET_INFO model byte (major model in the high nibble: 0x18 A1, 0x28 A2, 0x38 A3): an A1's
motor ignores SET_MOTOR_PWM (it turns at ``rate_hz`` from the MOTOCTL line); on an A2/A3 the
rate follows the PWM, ``rate_hz`` at the library's default PWM 660, and PWM 0 stops the motor.
Like a UART (and unlike a pty) it never blocks: bytes that do not fit are dropped and counted.
Fault injection: a stream already running at start (an unclean exit), a stall, garbage bytes.
Angles on the wire are clockwise seen from above, as on the real sensor.
"""

from __future__ import annotations

import errno
import os
import select
import struct
import threading
import time
import tty

import numpy as np
import serial

SYNC = 0xA5
SCAN_DESCRIPTOR = bytes([0xA5, 0x5A, 0x05, 0x00, 0x00, 0x40, 0x81])
INFO_DESCRIPTOR = bytes([0xA5, 0x5A, 0x14, 0x00, 0x00, 0x00, 0x04])
HEALTH_DESCRIPTOR = bytes([0xA5, 0x5A, 0x03, 0x00, 0x00, 0x00, 0x06])


class PtySerial(serial.Serial):
    """pyserial on a pty: modem lines (DTR, the A1's motor) do not exist there, so ignore them."""

    def _update_dtr_state(self) -> None:
        try:
            super()._update_dtr_state()
        except OSError:
            pass


def room_range_mm(x: float, y: float, heading: float, half_x: float, half_y: float, cw_deg: np.ndarray) -> np.ndarray:
    """Distance [mm] from (x, y) to the walls of the room [-half_x, half_x] x [-half_y, half_y]
    along beams at clockwise sensor angles ``cw_deg`` for a sensor facing ``heading`` [rad, CCW]."""
    a = heading - np.deg2rad(cw_deg)
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (half_x - x) / c, np.where(c < 0, (-half_x - x) / c, np.inf))
        ty = np.where(s > 0, (half_y - y) / s, np.where(s < 0, (-half_y - y) / s, np.inf))
    return np.minimum(tx, ty) * 1000.0


def encode_node(start: bool, quality: int, cw_deg: float, dist_mm: float) -> bytes:
    angle_q6 = int(round(cw_deg * 64.0)) % (360 * 64)
    dist_q2 = min(int(round(dist_mm * 4.0)), 0xFFFF)
    b0 = (quality & 0x3F) << 2 | (0 if start else 1) << 1 | (1 if start else 0)
    return struct.pack("<BHH", b0, angle_q6 << 1 | 1, dist_q2)


class RPLidarEmulator:
    """Emulated RPLidar (A1 by default) on a pseudo-terminal; ``port`` is the path to give the library."""

    def __init__(self, *, room_m: tuple[float, float] = (4.0, 3.0), pose: tuple[float, float, float] = (0.5, -0.25, 0.3),
                 rate_hz: float = 5.5, samples_per_rev: int = 360, range_max_m: float = 6.0,
                 stale_stream: bool = False, seed: int = 0, model: int = 0x18):
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self.master, False)
        self.port = os.ttyname(self._slave)
        self.half_x, self.half_y = room_m[0] / 2, room_m[1] / 2
        self.pose = pose
        self.rate_hz, self.n = rate_hz, samples_per_rev  # in force now; n changes at a revolution's start
        self.model, self.pwm_adjustable = model, model >> 4 >= 2
        self.sample_rate_hz = rate_hz * samples_per_rev
        self._rate_at_default_pwm = rate_hz
        self._k = 0  # index of the next node in its revolution
        self.range_max_mm = range_max_m * 1000.0
        self.rng = np.random.default_rng(seed)
        self.scanning = stale_stream  # an unclean exit left the sensor streaming
        self.motor_pwm = 0
        self.pwm_history: list[int] = []  # every SET_MOTOR_PWM received
        self.commands: list[int] = []
        self.dropped_bytes = 0
        self.revolutions = 0
        self._stall_until = 0.0
        self._pending_garbage = b""
        self._garbage_mid_rev = False  # hold the garbage until the revolution is half done
        self._flood = 0
        self._inbuf = bytearray()
        self._node = 0
        self._running = True
        self._thread = threading.Thread(target=self._run, name="rplidar-emulator", daemon=True)
        self._thread.start()

    # fault injection ---------------------------------------------------------------------
    def stall(self, seconds: float) -> None:
        """Go silent for ``seconds`` in mid-scan: no nodes, no answers (the stream then resumes)."""
        self._stall_until = time.monotonic() + seconds

    def inject_garbage(self, nbytes: int = 7) -> None:
        """Put random bytes on the line between two nodes (misaligns the 5-byte framing)."""
        self._pending_garbage = self.rng.integers(0, 256, nbytes, dtype=np.uint8).tobytes()

    def inject_start_node(self) -> None:
        """Put one garbage node on the line that passes the library's checks with its start flag set
        (5 bytes: the framing stays aligned), at a random angle, sent half-way round the revolution:
        line noise that happens to look like the start of a new revolution."""
        cw = float(self.rng.uniform(0.0, 360.0))
        self._pending_garbage = encode_node(True, int(self.rng.integers(1, 64)), cw, float(self.rng.uniform(100.0, 5000.0)))
        self._garbage_mid_rev = True

    def flood(self, n_nodes: int) -> None:
        """Send ``n_nodes`` nodes at once, as a consumer that fell behind finds them waiting."""
        self._flood = n_nodes

    def expected_range_m(self, ccw_rad: np.ndarray) -> np.ndarray:
        """Ground truth for the room at CCW sensor angles [rad] (the backend's convention) [m]."""
        x, y, h = self.pose
        return room_range_mm(x, y, h, self.half_x, self.half_y, -np.rad2deg(ccw_rad)) / 1000.0

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2.0)
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    # the device --------------------------------------------------------------------------
    def _send(self, data: bytes) -> None:
        if time.monotonic() < self._stall_until:
            self.dropped_bytes += len(data)  # a hung sensor answers nothing
            return
        try:
            n = os.write(self.master, data)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EIO):
                raise
            n = 0
        self.dropped_bytes += len(data) - n  # a UART drops what the receiver has no room for

    def _handle_requests(self) -> None:
        buf = self._inbuf
        while True:
            start = buf.find(bytes([SYNC]))
            if start < 0:
                buf.clear()
                return
            del buf[:start]
            if len(buf) < 2:
                return
            cmd = buf[1]
            if cmd & 0x80:  # size, payload, checksum follow
                if len(buf) < 3 or len(buf) < 4 + buf[2]:
                    return
                size = buf[2]
                payload = bytes(buf[3 : 3 + size])
                del buf[: 4 + size]
            else:
                payload = b""
                del buf[:2]
            self.commands.append(cmd)
            self._execute(cmd, payload)

    def _execute(self, cmd: int, payload: bytes) -> None:
        if cmd == 0x25 or cmd == 0x40:  # STOP, RESET
            self.scanning = False
        elif cmd == 0x50:  # GET_INFO: model (0x18: A1), firmware 1.29, hardware 7, serial
            self._send(INFO_DESCRIPTOR + bytes([self.model, 29, 1, 7]) + bytes(range(16)))
        elif cmd == 0x52:  # GET_HEALTH: good
            self._send(HEALTH_DESCRIPTOR + bytes([0, 0, 0]))
        elif cmd == 0x20 or cmd == 0x21:  # SCAN, FORCE_SCAN
            self._send(SCAN_DESCRIPTOR)
            self.scanning = True
            self._node = self._k = 0
        elif cmd == 0xF0 and len(payload) == 2:
            self.motor_pwm = struct.unpack("<H", payload)[0]
            self.pwm_history.append(self.motor_pwm)
            if self.pwm_adjustable:
                self.rate_hz = self._rate_at_default_pwm * self.motor_pwm / 660.0

    def _nodes(self, count: int) -> bytes:
        out = bytearray()
        x, y, h = self.pose
        self._half_at = None  # position in this batch after the node half-way round a revolution
        for i in range(count):
            k = self._k
            if k == 0:  # a new revolution: the motor speed in force sets its sample count
                self.revolutions += 1
                if self.rate_hz > 0:
                    self.n = max(2, round(self.sample_rate_hz / self.rate_hz))
                self._phase = float(self.rng.uniform(0.0, 360.0 / self.n))
            if k == self.n // 2:
                self._half_at = i + 1
            cw = (k * 360.0 / self.n + self._phase) % 360.0
            cw_q = round(cw * 64) / 64
            d = float(room_range_mm(x, y, h, self.half_x, self.half_y, np.array([cw_q]))[0])
            quality = 0 if d > self.range_max_mm else 47
            out += encode_node(k == 0, quality, cw_q, 0.0 if quality == 0 else d)
            self._node += 1
            self._k = (k + 1) % self.n
        return bytes(out)

    def _run(self) -> None:
        period = 1.0 / self.sample_rate_hz
        t_last = time.monotonic()
        self._phase = 0.0
        while self._running:
            r, _, _ = select.select([self.master], [], [], 0.005)
            if r:
                try:
                    self._inbuf += os.read(self.master, 4096)
                except OSError:
                    pass
                self._handle_requests()
            now = time.monotonic()
            if not self.scanning or now < self._stall_until or self.rate_hz <= 0:  # idle, hung or motor stopped
                t_last = now
                continue
            due = int((now - t_last) / period)
            if self._flood:
                due, self._flood = due + self._flood, 0
            if due:
                t_last += due * period
                data = self._nodes(due)
                if self._pending_garbage:
                    at = 1  # after the batch's first node, or after the node half-way round for a start node
                    if self._garbage_mid_rev:
                        at = self._half_at
                    if at is not None:
                        data = data[: 5 * at] + self._pending_garbage + data[5 * at :]
                        self._pending_garbage, self._garbage_mid_rev = b"", False
                self._send(data)
