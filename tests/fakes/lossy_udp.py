"""A UDP proxy on loopback that loses, duplicates and reorders datagrams (seeded), station -> robot.

The station talks to ``proxy.address``; the proxy forwards to the robot from its own socket and
relays the robot's replies back unchanged. ``delivered`` lists the datagrams it forwarded to the
robot, in delivery order.
"""

from __future__ import annotations

import select
import socket
import threading

import numpy as np


class LossyProxy:
    def __init__(self, robot_address: tuple[str, int], *, loss: float = 0.2, duplicate: float = 0.2,
                 reorder: float = 0.2, seed: int = 0):
        self.robot_address = robot_address
        self.loss, self.duplicate, self.reorder = loss, duplicate, reorder
        self.rng = np.random.default_rng(seed)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.station: tuple[str, int] | None = None
        self.delivered: list[bytes] = []
        self.lost = 0
        self._held: list[bytes] = []
        self._running = True
        self._thread = threading.Thread(target=self._run, name="lossy-proxy", daemon=True)
        self._thread.start()

    @property
    def address(self) -> tuple[str, int]:
        return self.front.getsockname()

    def _deliver(self, data: bytes) -> None:
        self.back.sendto(data, self.robot_address)
        self.delivered.append(data)

    def _forward(self, data: bytes) -> None:
        r = self.rng.random(3)
        if r[0] < self.loss:
            self.lost += 1
            return
        if r[1] < self.reorder and not self._held:
            self._held.append(data)  # goes out after the next one
            return
        self._deliver(data)
        if r[2] < self.duplicate:
            self._deliver(data)
        while self._held:
            self._deliver(self._held.pop())

    def _run(self) -> None:
        while self._running:
            ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            for sock in ready:
                data, addr = sock.recvfrom(65536)
                if sock is self.front:
                    self.station = addr
                    self._forward(data)
                elif self.station is not None:
                    self.front.sendto(data, self.station)

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)
        self.front.close()
        self.back.close()
