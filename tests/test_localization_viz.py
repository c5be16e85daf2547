"""The Rerun view of localisation (spider/observers/localization_viz.py): what it logs, read back from the .rrd."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from slam.map_io import GridMap
from spider.estimators.localization_runner import LocalizationView
from spider.observers.localization_viz import LocalizationViz, covariance_ellipse


@dataclass
class _Snap:
    t: float
    localization: LocalizationView | None


def test_the_two_sigma_ellipse_has_the_covariance_axes():
    ell = covariance_ellipse(np.array([1.0, 2.0]), np.diag([0.04, 0.01]))
    np.testing.assert_allclose(ell.max(axis=0), [1.4, 2.2], atol=1e-3)
    np.testing.assert_allclose(ell[0], ell[-1])


def test_the_cloud_and_estimate_are_logged_once_per_new_view_and_period(tmp_path: Path):
    import rerun as rr

    grid = GridMap(np.zeros((10, 10), dtype=np.int8), 0.1, (0.0, 0.0, 0.0))
    viz = LocalizationViz(grid, rrd_path=tmp_path / "loc.rrd", period_s=0.5)
    rng = np.random.default_rng(0)
    view = LocalizationView(1.0, rng.normal(size=(200, 3)), np.full(200, 1 / 200), np.zeros(3), np.eye(3) * 0.01, 1, 0.9, 0.0)
    viz.publish(_Snap(1.0, view))
    viz.publish(_Snap(1.1, view))  # same view: nothing new
    viz.publish(_Snap(1.2, replace(view, stamp=1.2)))  # a new view, but sooner than period_s
    viz.publish(_Snap(2.0, replace(view, stamp=2.0)))
    viz.publish(_Snap(2.1, None))
    assert viz.logged == 2
    rr.disconnect()
    assert (tmp_path / "loc.rrd").stat().st_size > 1000
