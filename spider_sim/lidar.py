"""A sweeping 2D lidar (RPLidar A1-like): the rays due in each physics step, cast from the pose then.

The head turns clockwise seen from above, as the real RPLidar does: sample ``j`` of a revolution
fires at ``t0 + (k * N + j) / (N * rate)`` with the beam at CCW angle ``phase - 2 pi j / N`` in the
sensor frame (the lidar site: x forward, y left, z up; the scan plane is the site's xy plane, so
it tilts with the body). ``phase`` is a random fraction of one sample step, so the angles do not
sit on whole degrees. Every physics step casts the samples due up to that step's time from the
site's pose then: :meth:`SweepingLidar.step_physics` (what SimRobot calls) runs ``mj_step`` and,
after each, casts at the step's start time (the poses ``mj_step`` leaves behind belong to that
time), at C speed through spider_sim/lidar_kernel.py; :meth:`SweepingLidar.step` casts up to
``data.time`` from the current poses for callers that step physics themselves. Rays hit geom group
0 only (floor and walls; the robot is in groups >= 1). One ``mujoco.mj_ray`` per sample (~1 us
in C): ``mj_multiRay`` would give the same hits but its per-call setup (bounding angles of every
geom within range, ~0.4 us per wall box) costs ~20 us for the ~4 rays of a step.

A revolution becomes a :class:`spider.robot.hal.LidarScan`: samples sorted by angle (CCW, ascending, in
[0, 2 pi)), each keeping its own time offset (the cast time minus ``stamp``, the cast time of the
revolution's first sample; offsets therefore run backwards with angle). Per revolution:
Gaussian range noise, random drop-outs, no return beyond ``grazing_dropout_deg`` incidence, below
``range_min_m`` or beyond ``range_max_m`` (NaN, quality 0); angles quantised to 1/64 deg and
ranges to 0.25 mm as the RPLidar protocol does; quality 1..63 = round(63 cos(incidence)
min(1, 3 m / range)), a signal-strength proxy. A gap longer than one revolution between two calls
(or time running backwards, e.g. after a reset) drops the partial revolution and restarts the sweep.
:meth:`SweepingLidar.set_rate` changes the motor speed (and with it the samples per revolution:
the RPLidar's sample rate is fixed); the sector cut is the robot's (spider.robot.lidar_mode.cut_sector).
"""

from __future__ import annotations

from collections import deque

import mujoco
import numpy as np

from spider.robot.description import LidarSpec
from spider.errors import ConfigError
from spider.robot.hal import LidarScan
from spider_sim.lidar_kernel import direct_entry, mujoco_functions

mj_ray, mju_mulMatMatT = mujoco.mj_ray, mujoco.mju_mulMatMatT

ANGLE_STEP_DEG = 1.0 / 64.0  # RPLidar angle_q6
RANGE_STEP_M = 0.25e-3  # RPLidar distance_q2 [mm / 4]
QUALITY_FULL_RANGE_M = 3.0  # quality falls off as 1 / range beyond this
MAX_QUEUED_SCANS = 200  # about 36 s at 5.5 Hz; older scans are dropped (counted in ``dropped``)


class SweepingLidar:
    """Casts the rays due at each physics step and assembles revolutions into LidarScans."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, spec: LidarSpec, site_id: int,
                 rng: np.random.Generator) -> None:
        if not (spec.rate_hz > 0 and spec.samples_per_rev >= 1 and 0 <= spec.range_min_m < spec.range_max_m):
            raise ConfigError(f"lidar: need rate_hz > 0, samples_per_rev >= 1, 0 <= range_min_m < range_max_m; got {spec}")
        if not 0 <= site_id < model.nsite:
            raise ConfigError(f"lidar: site id {site_id} out of range 0..{model.nsite - 1}")
        self.model, self.spec, self.site_id, self.rng = model, spec, site_id, rng
        self._groups = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # floor and walls only
        self._cos_grazing = np.cos(np.deg2rad(spec.grazing_dropout_deg))
        self._data: mujoco.MjData | None = None
        self._scans: deque[LidarScan] = deque(maxlen=MAX_QUEUED_SCANS)
        self.dropped = 0  # scans lost because nobody popped them
        self._c_available = mujoco_functions()
        self._sweep(int(spec.samples_per_rev), float(spec.rate_hz))
        self.reset(data)
        self._bind(data)

    def _sweep(self, n: int, rate_hz: float) -> None:
        """Beam angles and buffers for ``n`` samples per revolution at ``rate_hz`` revolutions/s."""
        self.n, self.rate_hz = n, rate_hz
        phase = self.rng.uniform(0.0, 2 * np.pi / n)
        true_angle = np.mod(phase - 2 * np.pi * np.arange(n) / n, 2 * np.pi)  # (N,) CCW, in firing order
        q6 = np.round(np.rad2deg(true_angle) / ANGLE_STEP_DEG).astype(np.int64) % round(360 / ANGLE_STEP_DEG)
        self._angle = np.deg2rad(q6 * ANGLE_STEP_DEG)  # (N,) reported, quantised
        self._order = np.argsort(self._angle, kind="stable")  # (N,) firing index -> ascending angle
        dirs = np.stack([np.cos(true_angle), np.sin(true_angle), np.zeros(n)], axis=1)  # (N, 3) site frame
        self._dirs = np.ascontiguousarray(np.concatenate([dirs, dirs]))  # (2N, 3): due rays are one slice
        # Sample k of the sweep lives in row k - k_rev (k_rev: first sample of this revolution):
        # rows 0..N-1 are the revolution being cast, rows N.. the samples past its end (at most
        # one step's worth) that move to the front once the revolution is finished.
        self._vec = np.zeros((2 * n, 3))  # world ray directions
        self._dist = np.full(2 * n, -1.0)
        self._geom = np.full(2 * n, -1, dtype=np.int32)
        self._normal = np.zeros((2 * n, 3))
        self._time = np.zeros(2 * n)  # cast time of each sample [s]
        self._rows = [(self._vec[i], self._geom[i:i + 1], self._normal[i]) for i in range(2 * n)]  # per-ray views
        self._rate = rate_hz * n  # samples per second
        # C-speed stepping (spider_sim/lidar_kernel.py) if libmujoco is reachable and a step is short
        short = self._rate * float(self.model.opt.timestep) < n / 4
        self._c_functions = self._c_available if short else None
        self._kernel = None

    def set_rate(self, rate_hz: float, samples_per_rev: int) -> None:
        """A new motor speed: ``samples_per_rev`` samples per revolution at ``rate_hz`` [Hz].

        The sweep restarts at the bound MjData's time (the partial revolution is dropped, as a
        motor settling on a new speed gives no clean turn); queued scans are kept.
        """
        if not (rate_hz > 0 and samples_per_rev >= 1):
            raise ConfigError(f"lidar: need rate_hz > 0 and samples_per_rev >= 1, got {rate_hz}, {samples_per_rev}")
        self._sweep(int(samples_per_rev), float(rate_hz))
        self._restart(float(self._data.time))

    def reset(self, data: mujoco.MjData) -> None:
        """Restart the sweep at ``data.time``; the partial revolution is dropped."""
        self._restart(float(data.time))

    def _restart(self, t: float) -> None:
        self._t0 = t
        self._k = 0  # next sample to cast (counted from t0)
        self._k_rev = 0  # first sample of the revolution being cast
        self._last_t = t

    def step(self, data: mujoco.MjData) -> None:
        """Cast the rays due since the previous call, from the lidar site's current pose."""
        if data is not self._data:
            self._bind(data)
        self.cast(data.time)

    def cast(self, t: float) -> None:
        """Cast the rays due up to time ``t`` [s] from the site pose now in the bound MjData.

        For a caller that knows the time the pose belongs to (after ``mj_step`` the poses belong to
        the time before the step). The MjData is the one given to the constructor or the last
        :meth:`step`. A gap longer than a revolution or time running backwards restarts the sweep.
        """
        if t < self._last_t:
            self._restart(t)
        self._last_t = t
        k_end = int((t - self._t0) * self._rate + 1e-9) + 1  # samples due up to t
        n = k_end - self._k
        if n <= 0:
            return
        if n > self.n:  # a long gap: start a fresh revolution now
            self._restart(t)
            n = k_end = 1
        row0, j0 = self._k - self._k_rev, self._k % self.n
        self._k = k_end
        mju_mulMatMatT(self._vec[row0:row0 + n], self._dirs[j0:j0 + n], self._xmat)  # site -> world: vec = dirs R^T
        m, d, pnt, groups, ray, rows, dist = self.model, self._data, self._xpos, self._groups, mj_ray, self._rows, self._dist
        for i in range(row0, row0 + n):  # one mj_ray per ray: cheaper than mj_multiRay's per-call setup for a few rays
            vec, geom, normal = rows[i]
            dist[i] = ray(m, d, pnt, vec, groups, 1, -1, geom, normal)
        self._time[row0:row0 + n] = t
        if self._k - self._k_rev >= self.n:
            self._finish_revolution()

    def step_physics(self, data: mujoco.MjData, nsteps: int) -> None:
        """``nsteps`` mj_steps of ``data``, each followed by the casts due at the step's start time."""
        if data is not self._data:
            self._bind(data)
        c = self._c_functions
        if c is None:
            cast, t, dt = self.cast, data.time, float(self.model.opt.timestep)
            for _ in range(nsteps):  # the poses after mj_step belong to the time before it
                mujoco.mj_step(self.model, data)
                cast(t)
                t += dt  # exactly as MuJoCo advances data.time
            return
        maddr, daddr, dt, n = self.model._address, data._address, float(self.model.opt.timestep), self.n
        while nsteps > 0:
            t = float(data.time)
            if t < self._last_t or int((t - self._t0) * self._rate + 1e-9) + 1 - self._k > n:
                self._restart(t)  # time ran backwards or a long gap: as cast() does
            args = (c[0], c[1], maddr, daddr, nsteps, t, dt, self._t0, self._rate, self._k, self._k_rev, n, self._dirs,
                    self._xpos, self._xmat, self._groups, self._vec, self._dist, self._geom, self._normal, self._time)
            if self._kernel is None:
                self._kernel = direct_entry(*args)
            done, t_last, self._k = self._kernel(*args)
            self._last_t = t_last
            nsteps -= done
            if self._k - self._k_rev >= n:
                self._finish_revolution()

    def _bind(self, data: mujoco.MjData) -> None:
        """Cache views of the site's pose in ``data`` (they stay valid for the MjData's life)."""
        self._data, self._kernel = data, None
        self._xpos = data.site_xpos[self.site_id]  # (3,)
        self._xmat = data.site_xmat[self.site_id].reshape(3, 3)  # (3, 3) view, site -> world

    def _finish_revolution(self) -> None:
        """Noise, drop-outs, quantisation and quality for the revolution in rows 0..N-1; queue its LidarScan."""
        s, n = self.spec, self.n
        vec, dist, normal, time = self._vec[:n], self._dist[:n], self._normal[:n], self._time[:n]
        cos_inc = np.abs(np.einsum("ij,ij->i", vec, normal))  # (N,)
        r = dist + self.rng.normal(0.0, s.range_noise_m, n)
        ok = (dist >= 0) & (cos_inc >= self._cos_grazing) & (self.rng.random(n) >= s.dropout_prob)
        ok &= (r >= s.range_min_m) & (r <= s.range_max_m)
        ranges = np.where(ok, np.round(r / RANGE_STEP_M) * RANGE_STEP_M, np.nan)
        strength = cos_inc * np.minimum(1.0, QUALITY_FULL_RANGE_M / np.where(ok, r, 1.0))
        quality = np.where(ok, np.clip(np.round(63 * strength), 1, 63), 0).astype(np.uint8)
        o, stamp = self._order, float(time[0])
        if len(self._scans) == self._scans.maxlen:
            self.dropped += 1
        self._scans.append(LidarScan(stamp=stamp, angles=self._angle[o], ranges=ranges[o],
                                     offsets=time[o] - stamp, quality=quality[o]))
        extra = self._k - self._k_rev - n  # samples already cast for the next revolution
        for buf in (self._vec, self._dist, self._geom, self._normal, self._time):
            buf[:extra] = buf[n:n + extra]
        self._k_rev += n

    def pop_scans(self) -> list[LidarScan]:
        """Complete revolutions since the last call, oldest first."""
        out = list(self._scans)
        self._scans.clear()
        return out
