"""The shadow twin: an observer of the state stream that predicts what the robot should do and says when it does not.

It subscribes to the stream (a bounded queue: when it falls behind the oldest snapshots are dropped
and counted, the loop never waits) and, in its own thread, feeds every snapshot's joint targets and
servo power (``Snapshot.q``, ``Snapshot.powered``) tick for tick to a nominal ``Predictor``. Over a
rolling window (``Thresholds.window_s``) it compares the predicted motion with the estimator's
(``Snapshot.pose``: SLAM or localisation plus odometry since its last scan), both re-anchored at
the window's first tick (spider/twin/residual.py), and raises alarms by the rule of
spider/twin/alarm.py. ``diagnosis_delay_s`` (2 s) of robot time after an alarm it hands the last
``diagnosis_window_s`` to a diagnosis in a worker thread (replays under fault hypotheses;
spider_sim/diagnosis.py in the sim) and goes on; inline (in step, no wall clock) the diagnosis runs in
that tick, so its answer comes at the same robot time for a seed. The delay lets the window hold the
fault: an alarm comes 1-3 s after a fault begins. A diagnosis whose best answer is a fault of one leg offers to walk without it (spider/twin/offer.py).

A gap in the snapshots (drops) steps the predictor over the gap with the newest targets and starts
a fresh window: a residual is never computed across ticks the predictor did not see.

``status_dict()`` is what the loop puts into ``Snapshot.twin`` each tick (a prebuilt dict, swapped
whole by the twin's thread, so reading it costs the loop nothing). Its keys:

- ``residual``: the newest window's residual (translation_m, heading_rad, along_m, lateral_m, per
  metre and per second, span_s, pred_m, est_m; pred_dv, pred_dw and the window's own
  ``threshold_heading_rad`` / ``threshold_lateral_m`` / ``threshold_shortfall_m``) or None before the first full window;
- ``series``: the last ``series_s`` of residuals, ``{"t": [...], "translation_m": [...], "heading_deg": [...]}``;
- ``predicted_path`` / ``estimated_path``: the window's paths [[x, y], ...] in the world frame, the
  prediction re-anchored on the estimate at the window's start (for the map view);
- ``alarm``: the alarm in force ``{"t_s", "kind", "detail"}`` or None; ``alarm_line``: one line for a status bar;
- ``diagnosis``: ``{"t_s", "ranked": [{"fault", "p"}, ...], "offer": {"action": "walk without L3", "leg", ...} | None}``, ``{"state": "running"|"unavailable"|"failed", ...}`` or None;
- ``leg``: the leg the best hypothesis names ("L3") or None, for the legs view;
- ``alarms``: how many so far; ``dropped``, ``gaps``: snapshots lost and windows restarted; ``thresholds``.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any, Callable

import numpy as np

from spider.runtime.stream import Snapshot, StateStream
from spider.twin.alarm import Thresholds, classify, front_range_m, moving, window_thresholds
from spider.twin.offer import offer
from spider.twin.predictor import Predictor
from spider.twin.residual import anchored_path, twist_changes, window_residual
from spider.twin.window import TwinWindow

Diagnose = Callable[[TwinWindow], list]  # window -> ranked [(label, probability)], best first


class ShadowTwin:
    """The nominal twin beside the loop. ``start()`` its thread; ``close()`` drains the queue and stops it.

    Without a ``stream`` it is an inline observer (``stream.attach(twin)``): what a headless sim run in
    step uses, where no wall clock is held, so the twin is deterministic for a seed as SLAM in step is.
    """

    name = "shadow"

    def __init__(self, predictor: Predictor, stream: StateStream | None = None, thresholds: Thresholds | None = None,
                 diagnose: Diagnose | None = None, footprint_m: float = 0.35, maxlen: int = 1000,
                 diagnosis_window_s: float = 5.0, series_s: float = 20.0, unavailable: str = "diagnosis unavailable",
                 compare_every: int = 5, diagnosis_delay_s: float = 2.0) -> None:
        self.predictor, self.th = predictor, thresholds or Thresholds()
        self.diagnose, self.footprint_m, self.unavailable = diagnose, float(footprint_m), unavailable
        self.compare_every = max(1, int(compare_every))  # ticks between residuals (5: 10 Hz at 50 Hz)
        self.sub = stream.subscribe(maxlen) if stream is not None else None  # None: attached inline (publish)
        keep_s = max(self.th.window_s, diagnosis_window_s) + 0.5
        self.diagnosis_window_s = float(diagnosis_window_s)
        # the diagnosis takes its window this long after the alarm: a fault raised 1-2 s after it began holds only
        # that much of the window, and every hypothesis (on from the window's start) explains it poorly; 2 s later
        # the window holds 3-4 s of it (robot time; the loop never waits for it either way)
        self.diagnosis_delay_s = float(diagnosis_delay_s)
        self._diag_due: tuple[float, float] | None = None  # (alarm's t, robot time its diagnosis takes the window)
        self._keep_s, self._series_s = keep_s, float(series_s)
        self._hist: deque[tuple] = deque()  # (t, q, powered, pred (3,), est (3,), qpos, qvel), oldest first
        self._series: deque[tuple[float, float, float]] = deque()
        self._scans: deque[tuple[float, Any]] = deque()  # (stamp, LidarScan) of the kept span, for a diagnosis
        self._est: deque[tuple[float, np.ndarray]] = deque()  # (stamp, pose) of each new estimator pose of a scan
        self._last: Snapshot | None = None
        self._over_since: float | None = None
        self._quiet_since: dict[str, float] = {}
        self._active: dict | None = None
        self._front = float("inf")
        self.alarms: list[dict] = []
        self.diagnoses: list[dict] = []
        self.residuals: list[dict] = []  # one per full window (for metrics' distribution)
        self.trace: list | None = None  # set to [] to keep (t, pred (3,), new estimator (stamp, pose) or None) per tick: offline tuning
        self.gaps = 0
        self.processed = 0
        self.start_t: float | None = None  # robot time of the first snapshot it saw [s] (the robot's clock need not start at 0)
        self.cpu_s = 0.0  # CPU time of this twin's work (predictor, residual, alarm) [s]
        self.sim_s = 0.0  # robot time it has followed [s]
        self._diag_thread: threading.Thread | None = None
        self._diag_state: dict | None = None
        self._status: dict = self._build_status(None, None)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    # ---- the thread -----------------------------------------------------------------------------
    def start(self) -> "ShadowTwin":
        if self.sub is None:
            raise RuntimeError("ShadowTwin.start needs a stream to subscribe to")
        self._thread = threading.Thread(target=self._run, name="shadow-twin", daemon=True)
        self._thread.start()
        return self

    def publish(self, snap: Snapshot) -> None:
        """Inline (``stream.attach``): headless sim runs in step, deterministic like SLAM in step."""
        self.process(snap)

    def _run(self) -> None:
        while True:
            snap = self.sub.get(timeout=0.1)
            if snap is None:
                if self.sub.closed or self._stop.is_set():
                    for s in self.sub.drain():
                        self.process(s)
                    return
                continue
            self.process(snap)

    def close(self, timeout_s: float = 60.0) -> None:
        """Process what is queued, stop the thread, wait for a running diagnosis."""
        self._stop.set()
        if self.sub is not None:
            self.sub.close()
        if self._thread is not None:
            self._thread.join(timeout_s)
        if self._diag_due is not None and self._hist:  # the run ended before the diagnosis was due: it runs on what there is
            t_alarm, self._diag_due = self._diag_due[0], None
            self._start_diagnosis(t_alarm)
        if self._diag_thread is not None:
            self._diag_thread.join(timeout_s)

    @property
    def dropped(self) -> int:
        return self.sub.dropped if self.sub is not None else 0

    # ---- one snapshot -----------------------------------------------------------------------------
    def process(self, snap: Snapshot) -> None:
        """Step the predictor with this tick's targets, compare, maybe alarm (also usable inline)."""
        c0 = time.thread_time()
        last = self._last
        dt = snap.t - last.t if last is not None else 0.02
        gap = last is not None and snap.tick != last.tick + 1
        if gap:
            self.gaps += 1
            self._hist.clear()
            self._est.clear()
            self._over_since = None
        pred = self.predictor.step(snap.q, snap.powered, max(dt, 1e-6))
        qpos, qvel = self.predictor.state()
        if self.start_t is None:
            self.start_t = float(snap.t)
        self._last = snap
        self.processed += 1
        self.sim_s += max(dt, 0.0)
        if snap.latest_scan is not None:
            self._scan = snap.latest_scan
        for event in snap.scans:
            self._scans.append((float(event.scan.stamp), event.scan))
        while self._scans and self._scans[0][0] < snap.t - self._keep_s:
            self._scans.popleft()
        hist = self._hist
        hist.append((snap.t, snap.q, snap.powered, pred, np.asarray(snap.pose, dtype=float), qpos, qvel))
        while hist and hist[0][0] < snap.t - self._keep_s:
            hist.popleft()
        est = self._est
        if snap.slam_pose is not None and (not est or snap.slam_stamp > est[-1][0]):
            est.append((float(snap.slam_stamp), np.asarray(snap.slam_pose, dtype=float)))
        while est and est[0][0] < snap.t - self._keep_s:
            est.popleft()
        if self.trace is not None:
            new = est[-1] if est and est[-1][0] == getattr(snap, "slam_stamp", None) else None
            self.trace.append((float(snap.t), [round(float(v), 5) for v in pred], bool(snap.powered),
                               None if new is None else (new[0], [round(float(v), 5) for v in new[1]]), round(self._front, 3)))
        if self.processed % self.compare_every == 0:  # the residual at 10 Hz: a drift over seconds needs no more
            res, paths = self._compare(snap)
            if self._diag_due is not None and snap.t >= self._diag_due[1] - 1e-9:
                t_alarm, self._diag_due = self._diag_due[0], None
                self._start_diagnosis(t_alarm)
            self._status = self._build_status(res, paths)
        self.cpu_s += time.thread_time() - c0

    def _window(self, span_s: float) -> list[tuple]:
        t_end = self._hist[-1][0]
        return [h for h in self._hist if h[0] >= t_end - span_s - 1e-9]

    def _compare(self, snap: Snapshot) -> tuple[dict | None, tuple | None]:
        """The window's residual at the estimator's own stamps (its poses of scans, no odometry extrapolation
        between them: at a reversal that lags the body by up to a scan period), the prediction interpolated there."""
        th = self.th
        win = self._window(th.window_s)
        est = [e for e in self._est if e[0] >= snap.t - th.window_s - 1e-9]
        if (win[-1][0] - win[0][0] < th.window_s - 0.03 or not all(h[2] for h in win) or len(est) < 2
                or est[-1][0] - est[0][0] < th.window_s - 0.5 or est[0][0] < win[0][0] - 1e-9):
            self._over_since = None
            return None, None
        t_tick = np.array([h[0] for h in win])
        pred_tick = np.array([h[3] for h in win])
        t = np.array([e[0] for e in est])
        est_poses = np.array([e[1] for e in est])
        pred = _interp_poses(t, t_tick, pred_tick)
        res = window_residual(t, pred, est_poses, self.th.turn_gain)
        res["pred_dv"], res["pred_dw"] = twist_changes(t_tick, pred_tick)  # how unsteady the window is: its thresholds (alarm.py)
        res["threshold_heading_rad"], res["threshold_lateral_m"], res["threshold_shortfall_m"] = window_thresholds(res, th)
        self.residuals.append({"t": snap.t, **{k: res[k] for k in ("translation_m", "heading_rad", "along_m", "lateral_m", "pred_m")},
                               "moving": moving(res, th)})
        self._series.append((snap.t, res["translation_m"], float(np.rad2deg(res["heading_rad"]))))
        while self._series and self._series[0][0] < snap.t - self._series_s:
            self._series.popleft()
        paths = (anchored_path(pred_tick, est_poses[0]), est_poses)
        found = None
        if moving(res, th):
            d_dir = float(np.arctan2(*(_direction(pred_tick[-25:])[::-1])))  # the last 0.5 s: about the body's frame now
            scan = getattr(self, "_scan", None)
            self._front = front_range_m(scan.scan.angles, scan.scan.ranges, d_dir) if scan is not None else float("inf")
            near = front_range_m(scan.scan.angles, scan.scan.ranges, 0.0, np.pi) if scan is not None else float("inf")
            colliding = self._active is not None and self._active["kind"] == "collision"
            k = int(np.searchsorted(t, t[-1] - th.recent_s - 1e-9))
            recent = window_residual(t[k:], pred[k:], est_poses[k:], th.turn_gain) if len(t) - k >= 4 else None
            found = classify(res, th, self._front, self.footprint_m, near, colliding, recent)
        self._alarm_rule(snap.t, found)
        return res, paths

    def _alarm_rule(self, t: float, found: tuple[str, str] | None) -> None:
        th = self.th
        if found is None:
            self._over_since = None
            if self._active is not None and t - self._active.get("_last_over", t) >= th.clear_s:
                self._active = None
            return
        if self._over_since is None:
            self._over_since = t
        if t - self._over_since < th.sustain_s - 1e-9:
            return
        kind, detail = found
        if self._active is not None and (self._active["kind"] == kind or kind != "collision"):
            # one episode, one alarm: a slip that grows into a shortfall the rule calls damage (or back) is the same
            # event; only something new in the robot's way is a new alarm
            self._active["_last_over"] = t
            return
        alarm = {"t_s": round(float(t), 3), "kind": kind, "detail": detail}
        self.alarms.append(alarm)
        self._active = {**alarm, "_last_over": t}
        if self.diagnose is None:
            self._start_diagnosis(t)  # says "unavailable" at once
        elif self._diag_due is None and not (self._diag_thread is not None and self._diag_thread.is_alive()):
            self._diag_due = (t, t + self.diagnosis_delay_s)
            self._diag_state = {"state": "running", "t_s": round(float(t), 3)}

    # ---- diagnosis ----------------------------------------------------------------------------------
    def _start_diagnosis(self, t: float) -> None:
        if self.diagnose is None:
            self._diag_state = {"state": "unavailable", "t_s": round(float(t), 3), "detail": self.unavailable}
            return
        if self._diag_thread is not None and self._diag_thread.is_alive():
            return  # one at a time: the running one answers for this alarm too
        window = self.window(self.diagnosis_window_s)
        self._diag_state = {"state": "running", "t_s": round(float(t), 3)}

        def work() -> None:
            try:
                ranked = [{"fault": str(f), "p": round(float(p), 4)} for f, p in self.diagnose(window)]
                entry = {"t_s": round(float(t), 3), "ranked": ranked, "offer": offer(ranked)}
                self.diagnoses.append(entry)
                self._diag_state = entry
            except Exception as exc:  # a diagnosis that fails must not take the twin down: reported, not raised
                self._diag_state = {"state": "failed", "t_s": round(float(t), 3), "detail": f"{type(exc).__name__}: {exc}"}

        if self.sub is None:  # in step (headless sim): robot time waits for it, as for SLAM in step, so a seed's run is one run
            work()
            return
        self._diag_thread = threading.Thread(target=work, name="shadow-diagnosis", daemon=True)
        self._diag_thread.start()

    def window(self, span_s: float) -> TwinWindow:
        """The last ``span_s`` of targets and estimates, from the shadow's state at its first tick re-anchored on the estimate."""
        win = self._window(span_s)
        first = win[0]
        qpos = self.predictor.anchored(first[5], first[4])
        scan_pairs = tuple((st, sc) for st, sc in self._scans if st >= first[0] - 1e-9)
        return TwinWindow(t=np.array([h[0] for h in win]), q_targets=np.array([h[1] for h in win]),
                          powered=np.array([h[2] for h in win], dtype=bool), start_qpos=qpos, start_qvel=first[6].copy(),
                          est_poses=np.array([h[4] for h in win]), scans=scan_pairs,
                          grid=self._last.map if self._last is not None else None)

    # ---- what others read -----------------------------------------------------------------------------
    def _build_status(self, res: dict | None, paths: tuple | None) -> dict:
        active = None if self._active is None else {k: v for k, v in self._active.items() if not k.startswith("_")}
        diag = self._diag_state
        leg = None
        if diag is not None and diag.get("ranked"):
            leg = str(diag["ranked"][0]["fault"]).split(".")[0].split(" ")[0]
        line = None
        if active is not None:
            line = f"{active['kind']} at {active['t_s']:.1f} s: {active['detail']}"
            if diag is not None and diag.get("ranked"):
                line += "; " + ", ".join(f"{r['fault']} ({r['p']:.2f})" for r in diag["ranked"][:3])
            elif diag is not None:
                line += f"; diagnosis {diag.get('state')}"
        s = self._series
        return {
            "residual": None if res is None else {k: round(float(v), 5) for k, v in res.items()},
            "series": {"t": [round(a, 3) for a, _, _ in s], "translation_m": [round(b, 4) for _, b, _ in s],
                       "heading_deg": [round(c, 3) for _, _, c in s]},
            "predicted_path": [] if paths is None else np.round(paths[0][::5, :2], 3).tolist(),
            "estimated_path": [] if paths is None else np.round(paths[1][::5, :2], 3).tolist(),
            "alarm": active, "alarm_line": line, "diagnosis": diag, "leg": leg,
            "alarms": len(self.alarms), "dropped": self.dropped, "gaps": self.gaps,
        }

    def status_dict(self) -> dict:
        return self._status

    def metrics(self) -> dict:
        """metrics.json's "twin": alarms, diagnosis, residual (its distribution over full moving windows), cost."""
        moving_res = [r for r in self.residuals if r["moving"]]

        def stats(key: str, f=abs) -> dict:
            v = np.array([f(r[key]) for r in moving_res]) if moving_res else np.zeros(0)
            return {"p50": round(float(np.percentile(v, 50)), 5), "p99": round(float(np.percentile(v, 99)), 5),
                    "max": round(float(v.max()), 5)} if len(v) else {"p50": None, "p99": None, "max": None}

        return {
            "alarms": list(self.alarms),
            "diagnosis": list(self.diagnoses),
            "residual": {"windows": len(moving_res), "translation_m": stats("translation_m"),
                         "heading_rad": stats("heading_rad"), "lateral_m": stats("lateral_m"),
                         "shortfall_m": stats("along_m", lambda a: max(-a, 0.0))},
            "diagnosis_state": None if self._diag_state is None else self._diag_state.get("state", "done"),
            "thresholds": self.th.to_dict(),
            "start_t_s": self.start_t, "dropped": self.dropped, "gaps": self.gaps, "processed": self.processed,
            "cpu_s": round(self.cpu_s, 4), "sim_s": round(self.sim_s, 3),
            "cpu_per_sim_s": round(self.cpu_s / self.sim_s, 5) if self.sim_s > 0 else None,
        }


def _interp_poses(t: np.ndarray, t_ref: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Poses (T_ref, 3) at times ``t_ref`` linearly interpolated at ``t`` (heading unwrapped first)."""
    yaw = np.unwrap(poses[:, 2])
    out = np.stack([np.interp(t, t_ref, poses[:, 0]), np.interp(t, t_ref, poses[:, 1]), np.interp(t, t_ref, yaw)], axis=1)
    out[:, 2] = (out[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return out


def _direction(pred: np.ndarray) -> np.ndarray:
    """Predicted direction of travel over the window in its first pose's body frame (2,)."""
    import se2

    d = se2.relative(pred[0], pred[-1])[:2]
    n = float(np.hypot(*d))
    return d / n if n > 1e-6 else np.array([1.0, 0.0])
