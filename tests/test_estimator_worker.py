"""The bounded-queue worker the threaded SLAM and localisation runners share: never blocks the
caller, drops the oldest scan when full (counted), never drops a command, serves latest-wins
requests, and hands the worker's exception to the caller."""

from __future__ import annotations

import threading

import pytest

from spider.estimators.worker import EstimatorWorker


class Held:
    """A process function that waits on a gate for its first item, so the queue fills behind it."""

    def __init__(self) -> None:
        self.gate, self.started = threading.Event(), threading.Event()
        self.seen: list = []
        self.served: list[dict] = []

    def process(self, item) -> None:
        self.started.set()
        self.gate.wait(5.0)
        self.seen.append(item)

    def serve(self, requests: dict) -> None:
        self.served.append(dict(requests))


def test_a_full_queue_drops_its_oldest_scan_but_never_a_command_and_keeps_the_order():
    h = Held()
    w = EstimatorWorker("test", h.process, queue_size=2)
    w.submit("scan0")
    assert h.started.wait(5.0)  # the worker holds scan0; the queue fills behind it
    w.submit("scan1")
    w.submit("set_pose", droppable=False)
    w.submit("scan2")
    w.submit("scan3")  # two scans queued already: scan1 goes
    h.gate.set()
    w.finish()
    assert h.seen == ["scan0", "set_pose", "scan2", "scan3"] and w.dropped == 1


def test_requests_are_latest_wins_and_served_after_the_next_item():
    h = Held()
    w = EstimatorWorker("test", h.process, h.serve, queue_size=4)
    w.submit("scan0")
    assert h.started.wait(5.0)
    for res in (0.1, 0.05):
        w.request("map", res)
    w.submit("scan1")
    h.gate.set()
    w.finish()
    assert h.seen == ["scan0", "scan1"] and h.served == [{"map": 0.05}]


def test_the_workers_exception_reaches_the_caller_with_its_label():
    def fail(item):
        raise ValueError("bad scan")

    w = EstimatorWorker("slam", fail, label="SLAM")
    w.submit("scan")
    with pytest.raises(RuntimeError, match="SLAM worker failed: ValueError"):
        w.finish()
    with pytest.raises(ValueError, match="queue_size"):
        EstimatorWorker("x", fail, queue_size=0)
