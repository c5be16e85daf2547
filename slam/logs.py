"""One reader for every log SLAM replays: CARMEN, MCAP (ours or any ROS 2 bag with LaserScan), spider msgpack.

``load_scans(path)`` detects the kind from the content, parses the whole log before anything runs
(a malformed line fails here, naming the file and line, not half-way through a replay) and returns
the scans in file order with the start pose the log states (a spider recording's spawn; the origin
for CARMEN). ``replay(kind, scans, start)`` feeds them to a ``SlamEngine`` with the preset of the
kind and finishes it: what `spider slam`, the benchmarks and the localisation's map building share.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from slam import carmen, mcap_log, spider_log


class LogError(ValueError):
    """A log that is missing, of an unknown kind or malformed; the message names the file."""


def load_scans(path: Path, max_scans: int | None = None,
               on_truncated: Callable[[str], Any] | None = None) -> tuple[str, list[Any], np.ndarray]:
    """Parse a whole log -> (kind 'carmen' | 'mcap' | 'spider', scans in file order, initial pose (3,)).

    ``on_truncated(message)`` is told when an MCAP recording was cut short (its recorder not closed):
    the scans before the cut are returned.
    """
    path = Path(path)
    try:
        if not path.is_file():
            raise LogError(f"log not found: {path}" + (" (a directory)" if path.is_dir() else ""))
        if mcap_log.is_mcap(path):
            header, scans = mcap_log.load_log(path)
            kind, start = "mcap", np.asarray(header.get("spawn") or np.zeros(3), dtype=float).reshape(3)
            if header.get("truncated") and on_truncated is not None:
                on_truncated(f"{path} was cut short (the recorder was not closed); replaying the {len(scans)} scans before the cut")
        elif spider_log.is_spider_log(path):
            header, scans = spider_log.load_log(path)
            kind, start = "spider", np.asarray(header.get("spawn") or np.zeros(3), dtype=float).reshape(3)
        else:
            scans, _odom = carmen.load_log(path)
            kind, start = "carmen", np.zeros(3)
    except (carmen.CarmenFormatError, spider_log.SpiderLogError, mcap_log.McapLogError) as exc:
        raise LogError(str(exc)) from exc
    if max_scans is not None:
        if max_scans < 1:
            raise LogError(f"--max-scans must be >= 1, got {max_scans}")
        scans = scans[:max_scans]
    return kind, scans, start


def replay(kind: str, scans: list[Any], start: Any, use_odometry: bool = True,
           progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None, global_thread: bool = True,
           stop: Callable[[], bool] | None = None) -> tuple[Any, dict]:
    """Feed every scan to a SlamEngine, finish it -> (engine, timing dict: scans, wall_s, data_s, ...).

    ``progress``: wraps the scans for a progress bar (e.g. tqdm). ``global_thread``: global SLAM on a
    worker thread beside the front end (slam/global_worker.py; the same trajectory, on two cores);
    False runs it in step (one thread, for per-stage CPU profiles). ``stop()``: asked before each
    scan; True ends the feed there (a stop signal), and the scans so far are finished as at the end.
    """
    from slam import SlamConfig, SlamEngine

    if kind == "carmen":
        config = SlamConfig.for_carmen() if use_odometry else SlamConfig.for_carmen_no_odometry()
    else:
        config = SlamConfig.for_lidar_360()
    if not use_odometry:
        config = config.with_changes(use_odometry=False)
    engine = SlamEngine(config, initial_pose=start, global_thread=global_thread)
    t0 = time.perf_counter()
    fed = 0
    for scan in (progress(scans) if progress is not None else scans):
        if stop is not None and stop():
            break
        odom = scan.odom_pose if use_odometry else None
        engine.add_scan(scan, odom_pose=odom, odom_cov=getattr(scan, "odom_cov", None))  # CARMEN scans have no covariance
        fed += 1
    engine.finish()
    wall = time.perf_counter() - t0
    scans = scans[:fed]
    stamps = np.array([s.stamp for s in scans])
    data_s = float(stamps.max() - stamps.min()) if len(stamps) > 1 else 0.0
    return engine, {
        "scans": len(scans), "wall_s": wall, "scans_per_s": len(scans) / max(wall, 1e-9), "data_s": data_s,
        "realtime_factor": data_s / max(wall, 1e-9), "loop_closures": int(engine.loop_closures),
    }
