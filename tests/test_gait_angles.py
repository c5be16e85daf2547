"""gait/angles.py: one wrap arithmetic for floats and arrays."""

import math

import numpy as np

from gait.angles import wrap_angle, wrap_angles


def test_angles_are_wrapped_into_minus_pi_to_pi():
    a = np.array([-7.0, -math.pi, -1.0, 0.0, 1.0, math.pi, 3 * math.pi / 2, 7.0])
    w = wrap_angles(a)
    assert np.all((w >= -math.pi) & (w < math.pi))
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))
    assert wrap_angles(math.pi) == -math.pi


def test_float_and_array_wraps_agree_bit_for_bit():
    a = np.random.default_rng(0).uniform(-20.0, 20.0, 1000)
    assert [wrap_angle(x) for x in a.tolist()] == wrap_angles(a).tolist()
