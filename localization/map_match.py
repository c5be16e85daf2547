"""Does the map match the place at all? The check beside the lost detector, on the same hit fraction.

The lost detector (amcl.py) handles a robot that *was* localised and lost it (kidnapping): it
re-initialises globally and the filter finds the robot again. On a map of another place (a room
map in the office) or a map with the wrong resolution there is nothing to find: the filter settles
on whatever pose explains the scan least badly, and the run ends with metres of error and no word.
What tells the two apart is the start: on a matching map the scan fits soon (in the twin the median
hit fraction is 0.95-1.0 within 2-4 s, also from a global spread over the office or the loop
world's look-alike corridors), on a wrong one it never does (room map in the office: at most 0.58;
the office map at twice its resolution: at most 0.77, at a pose 18 m off).

So: the map does not match when, from the first filter update, ``after_s`` seconds and
``min_updates`` updates have passed without the running median of the last ``window`` hit
fractions reaching ``hit_fraction``. The verdict is final (the check stops once it has matched or
not); it only reports and never changes the filter. A robot standing still gets no filter updates
and so no verdict.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class MapMatchCheck:
    """Feed ``update(stamp, hits)`` at every filter update; ``mismatch`` / ``reason`` once decided."""

    def __init__(self, hit_fraction: float = 0.85, after_s: float = 10.0, min_updates: int = 20, window: int = 5,
                 hit_m: float = 0.1) -> None:
        self.hit_fraction, self.after_s, self.min_updates, self.hit_m = hit_fraction, after_s, min_updates, hit_m
        self._recent: deque[float] = deque(maxlen=max(1, window))
        self._first: float | None = None
        self.updates = 0
        self.best = 0.0  # best running median so far
        self.matched = False  # the scans fitted the map (final)
        self.mismatch = False  # they did not, for the whole of the first after_s (final)
        self.reason: str | None = None

    @property
    def decided(self) -> bool:
        return self.matched or self.mismatch or self.after_s <= 0

    def update(self, stamp: float, hits: float) -> bool:
        """One filter update's hit fraction at the estimate; True on the update that decides a mismatch."""
        if self.decided:
            return False
        if self._first is None:
            self._first = stamp
        self.updates += 1
        self._recent.append(float(hits))
        median = float(np.median(self._recent))
        self.best = max(self.best, median)
        if median >= self.hit_fraction:
            self.matched = True
            return False
        if stamp - self._first < self.after_s or self.updates < self.min_updates:
            return False
        self.mismatch = True
        self.reason = (f"in the first {stamp - self._first:.1f} s ({self.updates} filter updates) no pose on the map explained "
                       f"the scans: at best {100 * self.best:.0f} % of the beams within {self.hit_m:g} m of a wall "
                       f"(a matching map: {100 * self.hit_fraction:.0f} % or more); "
                       "is it the map of this place, at its resolution?")
        return True
