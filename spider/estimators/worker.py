"""One worker thread beside the loop, fed through a bounded queue: what the threaded SLAM and localisation runners share.

The 50 Hz loop must never wait on a pose estimator (DESIGN.md). ``submit`` never blocks: when
``queue_size`` droppable items (scans) are already queued, the oldest of them is dropped and
counted; an item that is not droppable (a SetPose, a GlobalLocalize) is never dropped and keeps its
place among the scans, so commands apply in order with them. ``request(key, value)`` is latest
wins (say, a map at some resolution): what is pending is served after the next item, or alone.
An exception in the worker reaches the loop's thread at the next ``submit`` or at ``finish``.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Any, Callable


class EstimatorWorker:
    """A daemon thread running ``process(item)`` for each queued item and ``serve(requests)`` for pending requests.

    Args:
        name: the thread's name; ``label`` (default ``name``) names it in the error the loop sees.
        process: called in the worker with each item, in queue order.
        serve: called in the worker with the dict of requests pending (latest value per key).
        queue_size: droppable items kept at most (>= 1).
    """

    def __init__(self, name: str, process: Callable[[Any], None], serve: Callable[[dict], None] | None = None,
                 queue_size: int = 4, label: str | None = None) -> None:
        if queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {queue_size}")
        self.label = label or name
        self.dropped = 0  # droppable items dropped by a full queue
        self._process, self._serve = process, serve
        self._queue: deque[tuple[bool, Any]] = deque()  # (droppable, item)
        self._queue_size = int(queue_size)
        self._requests: dict = {}
        self._cv = threading.Condition()
        self._stop = False
        self._error: BaseException | None = None
        self.thread = threading.Thread(target=self._work, name=name, daemon=True)
        self.thread.start()

    def submit(self, item: Any, droppable: bool = True) -> None:
        """Queue ``item`` for the worker (never blocks; a full queue drops its oldest droppable item)."""
        self.raise_error()
        with self._cv:
            if droppable:
                queued = [i for i, (d, _) in enumerate(self._queue) if d]
                if len(queued) >= self._queue_size:
                    del self._queue[queued[0]]
                    self.dropped += 1
            self._queue.append((droppable, item))
            self._cv.notify()

    def request(self, key: Any, value: Any) -> None:
        """A latest-wins request: ``serve`` gets {key: value} (the newest value) after the next item."""
        with self._cv:
            self._requests[key] = value
            self._cv.notify()

    def _work(self) -> None:
        try:
            while True:
                with self._cv:
                    while not self._queue and not self._requests and not self._stop:
                        self._cv.wait()
                    if self._stop and not self._queue:
                        return
                    item = self._queue.popleft() if self._queue else None
                    requests, self._requests = self._requests, {}
                if item is not None:
                    self._process(item[1])
                if requests and self._serve is not None:
                    self._serve(requests)
        except BaseException as exc:  # surfaced in the loop's thread by submit/finish
            self._error = exc

    def raise_error(self) -> None:
        if self._error is not None:
            raise RuntimeError(f"{self.label} worker failed: {self._error!r}") from self._error

    def finish(self) -> None:
        """Process what is queued, stop the thread; raises what the worker raised."""
        with self._cv:
            self._stop = True
            self._cv.notify()
        self.thread.join()
        self.raise_error()
