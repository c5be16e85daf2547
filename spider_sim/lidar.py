"""A sweeping 2D lidar (RPLidar A1-like): the rays due in each physics step, cast from the pose then.

The head turns clockwise seen from above, as the real RPLidar does: sample ``j`` of a revolution
fires at ``t0 + (k * N + j) / (N * rate)`` with the beam at CCW angle ``phase - 2 pi j / N`` in the
sensor frame (the lidar site: x forward, y left, z up; the scan plane is the site's xy plane, so
it tilts with the body). ``phase`` is a random fraction of one sample step, so the angles do not
sit on whole degrees. :meth:`SweepingLidar.step` is called once per physics step (SimRobot calls
it between ``mj_step1`` and ``mj_step2``, where the site pose belongs to ``data.time``); it casts
the samples due since the previous call with ONE ``mujoco.mj_multiRay`` from the site's pose then,
against geom group 0 only (floor and walls; the robot is in groups >= 1). Cost: the call's setup
(bounding angles of every wall geom within range) dominates, about 0.4 us per wall box here.

A revolution becomes a :class:`spider.hal.LidarScan`: samples sorted by angle (CCW, ascending, in
[0, 2 pi)), each keeping its own time offset (the cast time minus ``stamp``, the cast time of the
revolution's first sample; offsets therefore run backwards with angle). Per revolution:
Gaussian range noise, random drop-outs, no return beyond ``grazing_dropout_deg`` incidence, below
``range_min_m`` or beyond ``range_max_m`` (NaN, quality 0); angles quantised to 1/64 deg and
ranges to 0.25 mm as the RPLidar protocol does; quality 1..63 = round(63 cos(incidence)
min(1, 3 m / range)), a signal-strength proxy. A gap longer than one revolution between two calls
(or time running backwards, e.g. after a reset) drops the partial revolution and restarts the sweep.
"""

from __future__ import annotations

from collections import deque

import mujoco
import numpy as np

from spider.description import LidarSpec
from spider.errors import ConfigError
from spider.hal import LidarScan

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
        self.n = n = int(spec.samples_per_rev)
        self.sample_dt_s = 1.0 / (spec.rate_hz * n)
        phase = rng.uniform(0.0, 2 * np.pi / n)
        true_angle = np.mod(phase - 2 * np.pi * np.arange(n) / n, 2 * np.pi)  # (N,) CCW, in firing order
        q6 = np.round(np.rad2deg(true_angle) / ANGLE_STEP_DEG).astype(np.int64) % round(360 / ANGLE_STEP_DEG)
        self._angle = np.deg2rad(q6 * ANGLE_STEP_DEG)  # (N,) reported, quantised
        self._order = np.argsort(self._angle, kind="stable")  # (N,) firing index -> ascending angle
        dirs = np.stack([np.cos(true_angle), np.sin(true_angle), np.zeros(n)], axis=1)  # (N, 3) site frame
        self._dirs = np.ascontiguousarray(np.concatenate([dirs, dirs]))  # (2N, 3): due rays are one slice
        self._groups = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # floor and walls only
        self._cutoff = spec.range_max_m + 5 * spec.range_noise_m + 0.01
        self._cos_grazing = np.cos(np.deg2rad(spec.grazing_dropout_deg))
        # one revolution, in firing order, written in place by mj_multiRay
        self._vec = np.zeros((n, 3))  # world ray directions
        self._dist = np.full(n, -1.0)
        self._geom = np.full(n, -1, dtype=np.int32)
        self._normal = np.zeros((n, 3))
        self._time = np.zeros(n)
        # scratch for the one step per revolution whose rays wrap into the next revolution
        self._w_vec, self._w_dist = np.zeros((n, 3)), np.zeros(n)
        self._w_geom, self._w_normal = np.zeros(n, dtype=np.int32), np.zeros((n, 3))
        self._rate = spec.rate_hz * n  # samples per second
        self._views: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}
        self._data: mujoco.MjData | None = None
        self._scans: deque[LidarScan] = deque(maxlen=MAX_QUEUED_SCANS)
        self.dropped = 0  # scans lost because nobody popped them
        self.reset(data)
        self._bind(data)

    def reset(self, data: mujoco.MjData) -> None:
        """Restart the sweep at ``data.time``; the partial revolution is dropped."""
        self._t0 = float(data.time)
        self._k = 0  # next sample to cast (counted from t0)
        self._last_t = self._t0
        self._chunks: list[tuple[int, int, float]] = []  # (first index, count, cast time) of this revolution

    def step(self, data: mujoco.MjData) -> None:
        """Cast the rays due since the previous call, from the lidar site's current pose."""
        if data is not self._data:
            self._bind(data)
        self.cast(data.time)

    def cast(self, t: float) -> None:
        """Cast the rays due up to time ``t`` [s] from the site pose now in the bound MjData.

        The fast path of :meth:`step` for a caller that knows the time the pose belongs to (SimRobot
        casts right after ``mj_step``, whose poses belong to the time before the step). The MjData
        is the one given to the constructor or to the last :meth:`step`.
        """
        if t < self._last_t:
            self.reset(self._data)
            self._t0 = t
        self._last_t = t
        k_end = int((t - self._t0) * self._rate + 1e-9) + 1  # samples due up to t
        n = k_end - self._k
        if n <= 0:
            return
        if n > self.n:  # a long gap: start a fresh revolution now
            self.reset(self._data)
            self._t0 = self._last_t = t
            n = k_end = 1
        j0 = self._k % self.n
        self._k = k_end
        views = self._views.get((j0, n)) or self._make_views(j0, n)
        dirs, vec, rows, dist, geoms, normals = views
        mju_mulMatMatT(vec, dirs, self._xmat)  # site frame -> world: vec = dirs R^T
        m, d, pnt, groups, ray = self.model, self._data, self._xpos, self._groups, mj_ray
        for i in range(n):  # one mj_ray per ray: cheaper than mj_multiRay's per-call setup for a few rays
            dist[i] = ray(m, d, pnt, rows[i], groups, 1, -1, geoms[i], normals[i])
        if j0 + n < self.n:
            self._chunks.append((j0, n, t))  # cast times are filled in once per revolution
            return
        if j0 + n == self.n:
            self._chunks.append((j0, n, t))
            self._finish_revolution()
            return
        a, b = self.n - j0, j0 + n - self.n  # the rays wrap into the next revolution
        normal = self._w_normal[:n]
        self._vec[j0:], self._dist[j0:], self._normal[j0:] = vec[:a], dist[:a], normal[:a]
        self._chunks.append((j0, a, t))
        self._finish_revolution()
        self._vec[:b], self._dist[:b], self._normal[:b] = vec[a:], dist[a:], normal[a:]
        self._chunks.append((0, b, t))

    def _bind(self, data: mujoco.MjData) -> None:
        """Cache views of the site's pose in ``data`` (they stay valid for the MjData's life)."""
        self._data = data
        self._xpos = data.site_xpos[self.site_id]  # (3,)
        self._xmat = data.site_xmat[self.site_id].reshape(3, 3)  # (3, 3) view, site -> world

    def _make_views(self, j0: int, n: int) -> tuple:
        """Buffers for ``n`` rays starting at firing index ``j0``: in place, or scratch when they wrap."""
        if j0 + n <= self.n:
            s = slice(j0, j0 + n)
            vec, dist, geom, normal = self._vec[s], self._dist[s], self._geom[s], self._normal[s]
        else:
            vec, dist, geom, normal = self._w_vec[:n], self._w_dist[:n], self._w_geom[:n], self._w_normal[:n]
        rows = [vec[i] for i in range(n)]  # (3,) views, one per ray
        views = (self._dirs[j0:j0 + n], vec, rows, dist, [geom[i:i + 1] for i in range(n)], [normal[i] for i in range(n)])
        self._views[(j0, n)] = views
        return views

    def _finish_revolution(self) -> None:
        """Noise, drop-outs, quantisation and quality for the revolution just cast; queue its LidarScan."""
        s, n = self.spec, self.n
        _, counts, cast_t = zip(*self._chunks)  # the chunks cover 0..N-1 in firing order
        self._time[:] = np.repeat(cast_t, counts)
        self._chunks.clear()
        cos_inc = np.abs(np.einsum("ij,ij->i", self._vec, self._normal))  # (N,)
        r = self._dist + self.rng.normal(0.0, s.range_noise_m, n)
        ok = (self._dist >= 0) & (cos_inc >= self._cos_grazing) & (self.rng.random(n) >= s.dropout_prob)
        ok &= (r >= s.range_min_m) & (r <= s.range_max_m)
        ranges = np.where(ok, np.round(r / RANGE_STEP_M) * RANGE_STEP_M, np.nan)
        strength = cos_inc * np.minimum(1.0, QUALITY_FULL_RANGE_M / np.where(ok, r, 1.0))
        quality = np.where(ok, np.clip(np.round(63 * strength), 1, 63), 0).astype(np.uint8)
        o, stamp = self._order, float(self._time[0])
        if len(self._scans) == self._scans.maxlen:
            self.dropped += 1
        self._scans.append(LidarScan(stamp=stamp, angles=self._angle[o], ranges=ranges[o],
                                     offsets=self._time[o] - stamp, quality=quality[o]))

    def pop_scans(self) -> list[LidarScan]:
        """Complete revolutions since the last call, oldest first."""
        out = list(self._scans)
        self._scans.clear()
        return out
