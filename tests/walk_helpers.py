"""Shared test helper: the gait engine driving the MuJoCo twin at 50 Hz, with a ground-truth trace.

The code lives in spider_eval/trace.py (so benchmarks use it without importing tests/); the fall
thresholds in spider/robot/fall.py.
"""

from __future__ import annotations

from se2 import wrap  # noqa: F401 (re-exported for the walking tests)
from spider.runtime.drive import DT  # noqa: F401
from spider.robot.fall import FALL_HEIGHT_M, FALL_TILT_RAD  # noqa: F401
from spider_eval.trace import Trace, make_engine, make_sim, run, stand_up  # noqa: F401
