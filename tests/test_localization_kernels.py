"""The filter's compiled kernels against plain numpy references: the speed work must not change the numbers.

Each kernel (likelihood look-ups on the padded table, the hit fraction, the dense KLD count, the
systematic resampling merge, the fused re-weighing, the heaviest cluster) is checked against the
straightforward numpy formulation it replaced, on clouds that reach off the map, straddle the yaw
seam and spread over many histogram bins.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from localization import LikelihoodField, clusters, kld_count, low_variance_indices
from localization.clustering import best_cluster
from localization.kld import kld_count_sorted
from localization.particle_filter import _reweigh
from slam.map_io import GridMap


def _office_like_map() -> GridMap:
    """Rooms with walls at random cells: 6 m x 4 m at 5 cm, origin off zero."""
    rng = np.random.default_rng(0)
    data = np.zeros((80, 120), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[:, 60] = 100
    data[40, :30] = 100
    data[rng.integers(0, 80, 60), rng.integers(0, 120, 60)] = 100
    data[70:, 100:] = -1
    return GridMap(data, 0.05, (-1.3, 0.7, 0.0))


def _reference_log_likelihoods(field: LikelihoodField, particles: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The per-beam floor-and-test formulation (the kernel before the padded table), in numpy:
    (log-likelihoods (N,), which end points are on the map (N, K))."""
    g = field.grid
    c, s = np.cos(particles[:, 2])[:, None], np.sin(particles[:, 2])[:, None]
    wx = particles[:, :1] + c * points[None, :, 0] - s * points[None, :, 1]
    wy = particles[:, 1:2] + s * points[None, :, 0] + c * points[None, :, 1]
    col = np.floor((wx - g.origin[0]) / g.resolution).astype(int)
    row = np.floor((wy - g.origin[1]) / g.resolution).astype(int)
    h, w = field.table.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    vals = np.full(row.shape, field.outside)
    vals[inside] = field.table[row[inside], col[inside]]
    return vals.sum(axis=1), inside


def test_the_likelihood_kernel_equals_the_per_beam_look_up_including_points_off_the_map():
    grid = _office_like_map()
    field = LikelihoodField(grid, sigma_hit=0.2, laser_likelihood_max_dist=1.0)
    rng = np.random.default_rng(1)
    # particles on and around the map (some outside it), beams up to 4 m: many end points off the map
    particles = np.column_stack([rng.uniform(-3.0, 7.0, 3000), rng.uniform(-1.0, 6.0, 3000), rng.uniform(-np.pi, np.pi, 3000)])
    angles = np.linspace(-np.pi, np.pi, 60, endpoint=False)
    points = np.column_stack([np.cos(angles), np.sin(angles)]) * rng.uniform(0.2, 4.0, 60)[:, None]
    ref, inside = _reference_log_likelihoods(field, particles, points)
    got = field.log_likelihood(particles, points)
    assert 0.2 < inside.mean() < 0.8  # many end points on the map and many off it
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
    # an end point exactly one cell past each edge and far beyond: the off-map value
    one = np.array([[0.0, 0.0, 0.0]])
    for xy in ([-1.3 - 0.01, 1.0], [-1.3 + 120 * 0.05 + 0.001, 1.0], [0.0, 0.7 - 0.001], [0.0, 0.7 + 80 * 0.05], [1e6, -1e6]):
        assert field.log_likelihood(one, np.array([xy]))[0] == pytest.approx(field.outside, abs=1e-12)


def test_the_hit_fraction_kernel_equals_the_distance_look_up():
    grid = _office_like_map()
    field = LikelihoodField(grid)
    rng = np.random.default_rng(2)
    for _ in range(200):
        pose = np.array([rng.uniform(-2.0, 6.0), rng.uniform(0.0, 5.5), rng.uniform(-np.pi, np.pi)])
        pts = rng.uniform(-4.0, 4.0, (60, 2))
        c, s = math.cos(pose[2]), math.sin(pose[2])
        xy = np.column_stack([pose[0] + c * pts[:, 0] - s * pts[:, 1], pose[1] + s * pts[:, 0] + c * pts[:, 1]])
        for hit_m in (0.05, 0.1, 0.3):
            assert field.hit_fraction(pose, pts, hit_m) == pytest.approx(float(np.mean(field.distance_at(xy) <= hit_m)), abs=1e-12)


def test_the_dense_kld_count_equals_the_sorting_one_and_a_huge_spread_falls_back_to_sorting():
    rng = np.random.default_rng(3)
    for _ in range(300):
        m = int(rng.integers(1, 6000))
        sd = rng.uniform(0.01, 6.0)
        poses = rng.normal([3.0, -4.0, 0.0], [sd, sd, min(sd, 3.0)], (m, 3))
        poses[:, 2] = np.mod(poses[:, 2] + np.pi, 2 * np.pi) - np.pi
        args = (0.5, np.deg2rad(10.0), 0.05, 0.99, 500, 5000)
        assert kld_count(poses, *args) == kld_count_sorted(poses, *args)
    # bins over 200 km: more than the dense array may hold; the sorted path answers
    wide = np.column_stack([rng.uniform(-1e5, 1e5, 4000), rng.uniform(-1e5, 1e5, 4000), rng.uniform(-3, 3, 4000)])
    assert kld_count(wide, 0.5, np.deg2rad(10.0), 0.05, 0.99, 500, 5000) == 4000


def test_the_systematic_resampling_merge_equals_binary_search():
    rng = np.random.default_rng(4)
    for n_in, n_out in ((1, 5), (7, 7), (5000, 5000), (5000, 500), (300, 9000)):
        w = rng.random(n_in) ** 8
        w /= w.sum()
        w[rng.random(n_in) < 0.2] = 0.0  # empty stretches of the cdf
        w /= w.sum()
        got = low_variance_indices(w, n_out, np.random.default_rng(5))
        cdf = np.cumsum(w)
        cdf[-1] = 1.0
        pointers = (np.random.default_rng(5).random() + np.arange(n_out)) / n_out
        np.testing.assert_array_equal(got, np.minimum(np.searchsorted(cdf, pointers, side="right"), n_in - 1))


def test_the_fused_reweigh_equals_the_numpy_formulas():
    rng = np.random.default_rng(6)
    w = rng.random(4000)
    w /= w.sum()
    w[:10] = 0.0
    ll = rng.uniform(-300.0, -30.0, 4000)
    fit, new = _reweigh(w, ll, 60.0, -0.6)
    assert fit == pytest.approx(float(w @ np.exp(ll / 60.0 + 0.6)), rel=1e-12)
    logw = np.log(np.maximum(w, 1e-300)) + ll
    ref = np.exp(logw - logw.max())
    np.testing.assert_allclose(new, ref / ref.sum(), rtol=1e-12, atol=1e-300)


def test_the_heaviest_cluster_in_one_call_equals_the_first_of_all_clusters():
    rng = np.random.default_rng(7)
    a = np.column_stack([rng.normal(1, 0.3, 3000), rng.normal(1, 0.3, 3000), rng.normal(np.pi - 0.05, 0.1, 3000)])
    a[:, 2] = np.mod(a[:, 2] + np.pi, 2 * np.pi) - np.pi  # straddles the yaw seam
    b = np.column_stack([rng.uniform(-5, 8, 2000), rng.uniform(-5, 8, 2000), rng.uniform(-np.pi, np.pi, 2000)])
    poses = np.vstack([a, b])
    for weights in (np.full(5000, 1 / 5000), rng.random(5000)):
        weights = weights / weights.sum()
        best, k = best_cluster(poses, weights)
        every = clusters(poses, weights)
        assert k == len(every) > 10
        assert best.weight == pytest.approx(every[0].weight, rel=1e-12) and best.count == every[0].count
        np.testing.assert_allclose(best.mean, every[0].mean, atol=1e-12)
        np.testing.assert_allclose(best.cov, every[0].cov, atol=1e-12)
