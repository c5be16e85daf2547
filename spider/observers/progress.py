"""Terminal progress of a run (tqdm on stderr): sim time, real-time factor, scans, loop closures, distance."""

from __future__ import annotations

import sys
import time
from typing import TextIO

from tqdm import tqdm


class Progress:
    """A progress bar over robot time; ``update`` is cheap, the bar redraws at most ``refresh_hz``.

    An observer of the loop's state stream: ``publish(snap)`` reads the elapsed time, scans, loop
    closures, distance and the command source's note from the snapshot.
    """

    name = "progress"

    def __init__(self, duration_s: float | None, enabled: bool = True, stream: TextIO | None = None, refresh_hz: float = 4.0) -> None:
        self._bar = tqdm(
            total=round(duration_s, 2) if duration_s and duration_s < float("inf") else None,
            unit="s",
            unit_scale=False,
            bar_format="{l_bar}{bar}| {n:.1f}/{total_fmt} s sim [{elapsed}<{remaining}{postfix}]" if duration_s else "{n:.1f} s sim [{elapsed}{postfix}]",
            file=stream or sys.stderr,
            disable=not enabled,
            dynamic_ncols=True,
            leave=True,
        )
        self._period = 1.0 / refresh_hz
        self._last = 0.0
        self._t0 = None  # robot time at the first update [s]
        self._wall0 = time.perf_counter()
        self._last_snap = None

    def publish(self, snap) -> None:
        self._last_snap = snap
        st = snap.status
        self.update(st["elapsed_s"], snap.scan_seq, st["loop_closures"], st["distance_m"], st.get("note", ""))

    def update(self, sim_s: float, scans: int, loop_closures: int, distance_m: float, note: str = "", force: bool = False) -> None:
        """Report the state at robot time ``sim_s`` (elapsed since the start) [s]; redraws at most ``refresh_hz``."""
        now = time.perf_counter()
        if now - self._last < self._period and not force:
            return
        self._last = now
        rtf = sim_s / max(now - self._wall0, 1e-9)
        self._bar.n = round(sim_s, 2)
        postfix = f"rtf {rtf:.1f}x, scans {scans}, loops {loop_closures}, {distance_m:.2f} m"
        self._bar.set_postfix_str(postfix + (f", {note}" if note else ""), refresh=False)
        if not force:  # the final state is drawn once, by close()
            self._bar.refresh()

    def close(self) -> None:
        """Draw the final state (the last snapshot's) and close the bar."""
        snap = self._last_snap
        if snap is not None:
            st = snap.status
            self.update(st["elapsed_s"], snap.scan_seq, st["loop_closures"], st["distance_m"], force=True)
            self._last_snap = None
        self._bar.close()


GOAL_OUTCOMES = (("failed", "failed"), ("canceled", "canceled"), ("active", "not finished"))


def goals_line(goals: list[dict]) -> str:
    """``goals: 1 reached, 1 failed: (5.50, 4.00) goal_in_obstacle; ...``: every goal not reached, with its reason
    (a goal still active when the run ended: "the run ended first")."""
    parts = [f"{sum(1 for g in goals if g.get('status') == 'succeeded')} reached"]
    for status, label in GOAL_OUTCOMES:
        these = [g for g in goals if g.get("status") == status]
        if these:
            why = "; ".join(f"({g['goal'][0]:.2f}, {g['goal'][1]:.2f}) {g.get('reason') or 'the run ended first'}" for g in these)
            parts.append(f"{len(these)} {label}: {why}")
    return "goals: " + ", ".join(parts)


def summary_lines(metrics: dict, out_dir: str) -> list[str]:
    """The end-of-run summary: what was measured and where the results are."""
    def get(key: str, fmt: str) -> str:
        v = metrics.get(key)
        return "n/a" if v is None else format(v, fmt)

    lines = [
        f"sim {get('sim_s', '.1f')} s in {get('wall_s', '.1f')} s wall (rtf {get('rtf', '.1f')}x), "
        f"{get('scans', 'd')} scans, {get('loop_closures', 'd')} loop closures, "
        f"walked {get('distance_m', '.2f')} m, falls {get('falls', 'd')}, tick overruns {get('tick_overruns', 'd')}",
    ]
    if metrics.get("ate_rmse_m") is not None:
        lines.append(
            f"ATE {get('ate_rmse_m', '.3f')} m (odometry {get('odometry_ate_rmse_m', '.3f')} m), map precision "
            f"{get('map_precision', '.2f')}, recall {get('map_recall', '.2f')}, chamfer {get('map_chamfer_m', '.3f')} m"
        )
    if metrics.get("interrupted"):
        name = metrics["interrupted"] if isinstance(metrics["interrupted"], str) else "SIGINT"
        lines.insert(0, f"interrupted by {name}: the outputs cover the run so far")
    if metrics.get("dropped_scans"):
        lines.append(f"SLAM dropped {metrics['dropped_scans']} scans (queue full)")
    if metrics.get("goals"):
        lines.append(goals_line(metrics["goals"]))
    lines.append(f"results in {out_dir}")
    return lines
