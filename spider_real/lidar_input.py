"""Lidar input: adafruit_rplidar's standard scan assembled into the same LidarScan as the sim.

The reader thread runs ``iter_measurements`` (never express mode: broken in this library) and cuts
revolutions at the sensor's start flag. Conversion to the contract: clockwise degrees -> CCW
radians in [0, 2 pi) sorted ascending, mm -> m, distance 0 or quality 0 -> NaN, per-sample time
offsets from the angle swept since the first sample times the revolution period (the median of
the recent measured ones).
Known failure modes are recovered from without restarting the process (stop, wait, clear the
input, start again; each counted by reason): a stale stream at start ("Incorrect descriptor
starting bytes"), a silent or stalled sensor ("Descriptor length mismatch", "Wrong body size"),
garbage on the line (flag / check-bit errors), and a consumer too slow (input buffer overflow;
the library's own silent node dropping is turned off). A half revolution is never published:
noise can pass the library's checks (a 5-byte garbage node with the start flag set keeps the
framing aligned and raises nothing), so every revolution cut at a start flag is checked before it
goes out (:class:`RevolutionCheck`): its clockwise sweep must span the whole 360 deg and its
sample count agree with the recent whole revolutions; else it is dropped and counted by reason in
``rejected`` (both halves of a revolution split by a false start flag fail). Its per-sample
offsets are spread over the median period of the recent whole turns.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter, deque
from typing import Any, Callable

import numpy as np

from spider.errors import BackendError, ConfigError
from spider.robot.hal import LidarModeInfo, LidarScan
from spider.robot.lidar_mode import RATE_RANGE_HZ, check_rate, check_sector, cut_sector

PWM_PER_HZ = 66.0  # A2/A3 motor PWM per revolution/s: the library's default PWM 660 turns an A2 at about 10 Hz
PWM_MODELS = (2, 3)  # model major (GET_INFO model byte >> 4) whose motor takes SET_MOTOR_PWM: A2, A3

REASONS = {
    "Incorrect descriptor starting bytes": "stale_stream",
    "Descriptor length mismatch": "no_descriptor",
    "Wrong body size": "stall",
    "New scan flags mismatch": "garbage",
    "Check bit not equal to 1": "garbage",
}


def revolution_to_scan(t0: float, period_s: float, cw_deg: np.ndarray, dist_mm: np.ndarray, quality: np.ndarray) -> LidarScan:
    """One revolution in acquisition order -> LidarScan (CCW rad ascending, m, NaN, offsets [s])."""
    swept = np.mod(cw_deg - cw_deg[0], 360.0)  # clockwise travel since the first sample [deg]
    offsets = swept / 360.0 * period_s
    angles = np.mod(-np.deg2rad(cw_deg), 2 * math.pi)
    angles[angles >= 2 * math.pi] = 0.0
    ranges = np.where((dist_mm > 0) & (quality > 0), dist_mm / 1000.0, np.nan)
    order = np.argsort(angles, kind="stable")
    return LidarScan(
        stamp=t0,
        angles=angles[order],
        ranges=ranges[order],
        offsets=offsets[order],
        quality=quality[order].astype(np.uint8),
    )


def _end_angle(cw_deg: np.ndarray) -> float:
    """Median of a few clockwise angles [deg] that lie close together, robust to one stray node and to 0/360."""
    rel = np.mod(cw_deg - cw_deg[0] + 180.0, 360.0) - 180.0
    return float(cw_deg[0] + np.median(rel))


class RevolutionCheck:
    """Is a revolution cut at two start flags a whole turn? Judged against the recent whole turns.

    Checks, in order (the first that fails names the reason): ``coverage``: the clockwise span
    from its first to its last samples (the median of ``end_samples`` at each end, so one stray node
    there, such as the false start node itself, does not count) plus one step (360 / N deg) is
    360 deg within ``coverage_steps`` steps; ``samples``: N within ``samples_tol`` of the median of
    the last ``history`` whole turns; ``period``: with no history yet, the turn's period as the
    reader timed it between the two start flags outside ``period_range_s`` (a 1-2 ms "revolution"
    is never a whole turn). The angles of single nodes inside the turn are not judged: Slamtec's own
    SDK does not trust the angles of no-return nodes either (it re-interpolates them). The period a
    published turn's offsets are spread over is the median of the recent plausible periods: the
    reader times start flags when it gets to them, so one turn read late from the buffer (in a
    burst of a few ms) still gets the motor's period. A whole turn updates the history even when
    its count is rejected, so a real change of motor speed is followed after a few turns.
    """

    def __init__(self, *, history: int = 5, end_samples: int = 3, coverage_steps: float = 3.0,
                 samples_tol: float = 0.15, period_range_s: tuple[float, float] = (0.03, 1.0)):
        self.end_samples, self.coverage_steps = end_samples, coverage_steps
        self.samples_tol, self.period_range_s = samples_tol, period_range_s
        self._counts: deque[int] = deque(maxlen=history)
        self._periods: deque[float] = deque(maxlen=history)

    def reset(self) -> None:
        """Forget the history (the motor speed was changed on purpose)."""
        self._counts.clear()
        self._periods.clear()

    @property
    def period_s(self) -> float | None:
        """Median period of the recent whole turns [s], None before the first."""
        periods = list(self._periods)  # a copy: the reader thread appends meanwhile
        return float(np.median(periods)) if periods else None

    @property
    def samples_per_rev(self) -> int | None:
        counts = list(self._counts)
        return int(np.median(counts)) if counts else None

    def __call__(self, cw_deg: np.ndarray, period_s: float) -> tuple[str | None, float]:
        """(None, period to use [s]) if whole, else (the reason it is not, nan). ``cw_deg``: (N,) in
        acquisition order; ``period_s``: time between its start flag and the next, as read."""
        n = len(cw_deg)
        k = min(self.end_samples, n // 2)
        if k < 1:
            return "coverage", math.nan
        step = 360.0 / n
        span = np.mod(_end_angle(cw_deg[-k:]) - _end_angle(cw_deg[:k]), 360.0) + step  # clockwise [deg]
        if not 360.0 - self.coverage_steps * step <= span < 360.0 + self.coverage_steps * step:
            return "coverage", math.nan
        n_med = self.samples_per_rev
        self._counts.append(n)
        lo, hi = self.period_range_s
        if lo <= period_s <= hi:
            self._periods.append(period_s)
        if n_med is not None and abs(n - n_med) > self.samples_tol * n_med:
            return "samples", math.nan
        period = self.period_s
        return ("period", math.nan) if period is None else (None, period)


class _Overflow(Exception):
    pass


class LidarInput:
    """An RPLidar on a serial port, read by a background thread into complete LidarScans."""

    def __init__(self, port: str = "/dev/ttyUSB0", *, serial_factory: Callable[..., Any] | None = None,
                 baudrate: int = 115200, timeout_s: float = 1.0, max_buffer_nodes: int = 500,
                 min_samples: int = 20, settle_s: float = 0.05, max_backoff_s: float = 2.0,
                 clock: Callable[[], float] = time.monotonic, queue_size: int = 16,
                 nominal_rate_hz: float = 5.5, nominal_samples_per_rev: int = 360):
        self.port, self.baudrate, self.timeout_s = port, baudrate, timeout_s
        self.serial_factory = serial_factory
        self.max_buffer_bytes = max_buffer_nodes * 5
        self.min_samples, self.settle_s, self.max_backoff_s = min_samples, settle_s, max_backoff_s
        self.clock = clock
        self.recoveries: Counter[str] = Counter()  # reason -> count
        self.scans_published = 0
        self.scans_dropped = 0  # revolutions not whole (see ``rejected``), or the queue was full (oldest dropped)
        self.rejected: Counter[str] = Counter()  # revolutions that were not whole turns, by reason (RevolutionCheck)
        self.check = RevolutionCheck()
        self.info: dict | None = None  # GET_INFO (model, firmware, hardware, serial), read by the reader thread
        self._info_ready = threading.Event()
        self.nominal_rate_hz, self.nominal_samples_per_rev = nominal_rate_hz, nominal_samples_per_rev
        self._pwm = 660  # motor PWM sent whenever the motor is started (adafruit_rplidar.DEFAULT_MOTOR_PWM)
        self._pwm_pending: int | None = None  # a new PWM for the reader thread to send (all serial I/O is its)
        self._requested_rate_hz: float | None = None
        self._sector: tuple[float, float] | None = None
        self._queue: deque[LidarScan] = deque(maxlen=queue_size)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lidar: Any = None

    # lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Open the port, start the motor and the reader thread."""
        try:
            from adafruit_rplidar import RPLidar, RPLidarException
        except ImportError as exc:
            raise BackendError(f"the lidar needs adafruit-circuitpython-rplidar and pyserial ({exc}): pip install -e .[real]") from exc

        factory, owner = self.serial_factory, self

        class _Lidar(RPLidar):
            def connect(self) -> None:  # open through the injected factory (a pty in tests)
                if factory is None:
                    return super().connect()
                self._serial_port = factory(self.port, self.baudrate, timeout=self.timeout)

            def start_motor(self) -> None:  # the library restarts the motor at its default PWM: keep ours
                self._control_motor(True)  # A1: the DTR (MOTOCTL) line
                self.set_pwm(owner._pwm)  # A2/A3
                self.motor_running = True

        try:
            self._lidar = _Lidar(None, self.port, baudrate=self.baudrate, timeout=self.timeout_s)
        except (RPLidarException, OSError) as exc:
            raise BackendError(f"cannot open the lidar on {self.port}: {exc}; check the USB cable, pass another port (--lidar-port) or run without the lidar (--no-lidar)") from exc
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="rplidar-reader", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread, the scan and the motor; close the port."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=self.timeout_s + 1.0)
        if self._lidar is not None:
            for action in (self._lidar.stop, self._lidar.stop_motor, self._lidar.disconnect):
                try:
                    action()
                except Exception:  # shutting down: best effort on a sensor that may be gone
                    pass
            self._lidar = None

    def scans(self) -> list[LidarScan]:
        """Complete revolutions since the last call, oldest first, cut to the mode's sector."""
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        sector = self._sector
        return out if sector is None else [cut_sector(s, sector) for s in out]

    # lidar mode ----------------------------------------------------------------------------
    @property
    def model_major(self) -> int | None:
        """1 = A1, 2 = A2, 3 = A3, 6 = S1 ... (GET_INFO model byte >> 4); None until it answered."""
        return None if self.info is None else int(self.info["model"]) >> 4

    def set_mode(self, rate_hz: float | None, sector: tuple[float, float] | None) -> LidarModeInfo:
        """Motor rate [Hz] (A2/A3 only; None: leave) and sector (None: 360 deg); see spider.robot.hal.LidarModeControl.

        The rate becomes a motor PWM (open loop, PWM_PER_HZ per Hz), sent by the reader thread; the
        rate reported afterwards is the one measured from the revolutions. ConfigError, nothing
        changed, on an A1 (its motor rate is fixed), outside the model's range, or before the
        sensor has told its model (GET_INFO).
        """
        sector = check_sector(sector)
        pwm = rate = None
        if rate_hz is not None:
            if not self._info_ready.wait(3 * self.timeout_s):
                raise ConfigError("lidar rate: the sensor has not told its model yet (no GET_INFO answer); only the sector can be set now")
            major = self.model_major
            if major not in PWM_MODELS:
                raise ConfigError(f"lidar rate: the motor rate of this {self._model_name()} is fixed (its motor does not take "
                                  "SET_MOTOR_PWM; only A2/A3 do); only the sector can be set")
            rate = check_rate(rate_hz, RATE_RANGE_HZ[major], where=f"lidar rate_hz ({self._model_name()})")
            pwm = min(1023, max(1, round(PWM_PER_HZ * rate)))
        self._sector = sector
        if pwm is not None:
            with self._lock:
                self._pwm, self._requested_rate_hz, self._pwm_pending = pwm, rate, pwm
        return self.mode()

    def mode(self) -> LidarModeInfo:
        """The mode in force: rate and samples per revolution as measured once the sensor turns."""
        period, n = self.check.period_s, self.check.samples_per_rev
        if period is not None and self._pwm_pending is None:
            rate = 1.0 / period
        else:
            rate = self._requested_rate_hz if self._requested_rate_hz is not None else self.nominal_rate_hz
        major = self.model_major
        adjustable = major in PWM_MODELS
        if major is None:
            note = "sensor model not known yet (waiting for GET_INFO); sector cut in software"
        elif adjustable:
            lo, hi = RATE_RANGE_HZ[major]
            note = f"{self._model_name()}: motor {lo:g}-{hi:g} Hz by PWM (rate shown as measured); sector cut in software"
        else:
            note = f"{self._model_name()}: scan rate fixed (motor not PWM-controlled); sector cut in software"
        return LidarModeInfo(float(rate), self._sector, int(n if n is not None else self.nominal_samples_per_rev), adjustable, note)

    def _model_name(self) -> str:
        major = self.model_major
        if major is None:
            return "RPLidar (model unknown)"
        return f"RPLidar A{major}" if major in (1, 2, 3) else f"RPLidar model 0x{int(self.info['model']):02x}"

    @property
    def recovery_count(self) -> int:
        return sum(self.recoveries.values())

    # the reader thread ----------------------------------------------------------------------
    def _run(self) -> None:
        from adafruit_rplidar import RPLidarException

        failures = 0
        while not self._stop.is_set():
            try:
                self._read_until_error()
            except RPLidarException as exc:
                self._recover(REASONS.get(str(exc), "protocol"), failures)
            except _Overflow:
                self._recover("buffer_overflow", failures)
            except (OSError, ValueError) as exc:  # serial.SerialException is an OSError
                self._recover("serial_error", failures)
                if self._stop.wait(min(self.max_backoff_s, 0.2 * 2**failures)):
                    break
            else:
                continue
            failures = min(failures + 1, 6)

    def _read_until_error(self) -> None:
        lidar = self._lidar
        if self.info is None:  # before the first scan (a stale stream makes it fail: recovered as any other)
            self.info = lidar.info
            self._info_ready.set()
        rev: list[tuple[float, float, int]] | None = None  # (cw deg, mm, quality) since the last start flag
        t_start = 0.0
        for new_scan, quality, angle, dist in lidar.iter_measurements(max_buf_meas=0):
            if self._stop.is_set():
                return
            if lidar._serial_port.in_waiting > self.max_buffer_bytes:
                raise _Overflow
            if self._pwm_pending is not None:  # a new motor speed: the turn under way is dropped, the history restarts
                with self._lock:
                    pwm, self._pwm_pending = self._pwm_pending, None
                lidar.set_pwm(pwm)
                self.check.reset()
                rev = None
                continue
            if new_scan:
                t = self.clock()
                if rev is not None:
                    self._publish(t_start, t - t_start, rev)
                rev, t_start = [], t
            if rev is not None:
                rev.append((angle, dist, quality))

    def _publish(self, t0: float, period_s: float, rev: list[tuple[float, float, int]]) -> None:
        a = np.array(rev, dtype=float).reshape(-1, 3)  # (N, 3)
        reason, period_s = ("samples", math.nan) if len(rev) < self.min_samples else self.check(a[:, 0], period_s)
        if reason is not None:
            self.rejected[reason] += 1
            self.scans_dropped += 1
            return
        scan = revolution_to_scan(t0, period_s, a[:, 0], a[:, 1], a[:, 2].astype(np.int64))
        with self._lock:
            if len(self._queue) == self._queue.maxlen:
                self.scans_dropped += 1
            self._queue.append(scan)
            self.scans_published += 1

    def _recover(self, reason: str, failures: int) -> None:
        """Stop the scan, let the line go quiet, clear the input; the loop then starts again."""
        self.recoveries[reason] += 1
        lidar = self._lidar
        try:
            lidar.stop()  # STOP, then clear_input
            self._stop.wait(self.settle_s * (1 + failures))
            lidar._serial_port.reset_input_buffer()
        except Exception:  # the port itself failed: the next start() reports it again
            lidar.scanning = False
