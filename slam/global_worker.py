"""Global SLAM on its own thread, fed the front end's keyframes in order (Cartographer's split).

The front end (local SLAM) never reads global SLAM's state, and global SLAM is a function of the
sequence of keyframes it is given, so running ``GlobalSlam.add`` on a worker thread, strictly in the
order the keyframes come, gives the same graph, the same loop closures and the same trajectory as
running it in step: only *when* it happens changes. The two halves overlap on two cores because the
heavy parts on both sides are numba kernels that release the GIL (branch-and-bound, ray casting,
ICP, the block LDL^T). What differs: the pose ``SlamEngine.add_scan`` returns for a scan uses the
local -> global correction global SLAM had reached by then (``correction``), not the one after this
scan's keyframe; ``trajectory()`` waits for the worker and is the in-step one.

The queue is bounded (``max_pending`` keyframes), so a front end faster than global SLAM waits
instead of holding an unbounded backlog of scans and submaps. An exception on the worker is raised
again in the caller's thread at the next ``add`` or ``drain``.
"""

from __future__ import annotations

import queue
import threading

import numpy as np

from slam.global_slam import GlobalSlam
from slam.local_slam import LocalResult


class GlobalWorker:
    """Runs ``glob.add`` for each keyframe on one thread, in order; ``drain()`` waits until it caught up."""

    def __init__(self, glob: GlobalSlam, max_pending: int = 256) -> None:
        self.glob = glob
        self.correction = glob.correction()  # local -> global transform (3,) after the last keyframe done
        self._queue: queue.Queue = queue.Queue(max_pending)
        self._error: BaseException | None = None
        self._count = 0
        self._thread = threading.Thread(target=self._run, name="slam-global", daemon=True)
        self._thread.start()

    def add(self, result: LocalResult, match_points: np.ndarray) -> int:
        """Queue a keyframe for ``GlobalSlam.add``; returns its keyframe index (known before it is added)."""
        self._raise()
        if not self._thread.is_alive():
            raise RuntimeError("the global SLAM worker was closed")
        self._queue.put((result, match_points))
        self._count += 1
        return self._count - 1

    def drain(self) -> None:
        """Wait until every queued keyframe is in the graph (then ``glob`` may be read)."""
        self._queue.join()
        self._raise()

    def close(self) -> None:
        """Drain and stop the thread."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self._raise()

    def _raise(self) -> None:
        if self._error is not None:
            raise RuntimeError("global SLAM failed on its worker thread") from self._error

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                if self._error is None:
                    self.glob.add(*item)
                    self.correction = self.glob.correction()
            except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
                self._error = exc
            finally:
                self._queue.task_done()
