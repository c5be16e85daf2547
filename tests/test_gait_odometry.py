"""Gait odometry: exact integration of constant twists, covariance growing with distance and turning."""

from __future__ import annotations

import numpy as np

from gait.odometry import GaitOdometry


def test_constant_twist_integrates_to_the_arc() -> None:
    odo = GaitOdometry()
    v, w, t = 0.1, 0.5, 4.0
    for _ in range(400):
        odo.integrate(np.array([v, 0.0, w]), t / 400)
    th = w * t
    assert np.allclose(odo.pose, [v / w * np.sin(th), v / w * (1 - np.cos(th)), th], atol=1e-6)
    assert np.isclose(odo.distance_m, v * t) and np.isclose(odo.turned_rad, th)


def test_covariance_grows_with_distance_and_with_turning_and_stays_symmetric_psd() -> None:
    odo = GaitOdometry()
    traces = []
    for k in range(200):
        odo.integrate(np.array([0.1, 0.0, 0.0]) if k < 100 else np.array([0.0, 0.0, 0.5]), 0.05)
        traces.append(np.trace(odo.cov))
        assert np.allclose(odo.cov, odo.cov.T) and np.all(np.linalg.eigvalsh(odo.cov) >= -1e-15)
    assert np.all(np.diff(traces) > 0)
    assert np.isclose(odo.cov[0, 0], odo.sigma_xy_per_sqrt_m**2 * 0.5, rtol=1e-6)  # after 0.5 m straight


def test_standing_still_adds_no_uncertainty() -> None:
    odo = GaitOdometry()
    for _ in range(50):
        odo.integrate(np.zeros(3), 0.02)
    assert np.all(odo.cov == 0) and np.all(odo.pose == 0)
