"""The parts of the loop's estimator slot an evaluation estimator does not have: no map, no debug grids.

Evaluation puts things in the slot that only track poses (a bare engine wrapper, a tee of runners,
SLAM on drifted odometry); they take these defaults and add ``submit`` and ``latest``.
"""

from __future__ import annotations


class PosesOnly:
    """Defaults of spider.runtime.protocols.PoseEstimator for an estimator that makes no map."""

    latest_map = None
    loop_closures = 0
    dropped = 0

    def request_map(self, resolution_m: float) -> None:
        pass

    def debug(self) -> dict:
        return {}

    def finish(self) -> None:
        pass
