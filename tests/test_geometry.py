"""Angle wrapping and the tracking errors of SPEC (7)-(8)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from toolbox.geometry import tracking_errors, wheel_speeds, wrap_angle


@given(st.floats(-1e4, 1e4))
def test_wrap_is_in_range_and_congruent(a):
    w = float(wrap_angle(a))
    assert -math.pi <= w < math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)


@given(st.floats(-math.pi, math.pi, exclude_max=True))
def test_wrap_leaves_angles_in_range_exactly(a):
    assert float(wrap_angle(a)) == a


def test_wrap_by_hand():
    np.testing.assert_allclose(
        wrap_angle([3 * math.pi / 2, -3 * math.pi / 2, math.pi, 7.0]),
        [-math.pi / 2, math.pi / 2, -math.pi, 7.0 - 2 * math.pi],
    )


def test_tracking_errors_by_hand():
    state = np.array([[1.0, 1.0, math.pi / 2, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0]])
    target = np.array([[1.0, 3.0], [-1.0, 0.0]])
    d, alpha = tracking_errors(state, target)
    np.testing.assert_allclose(d, [2.0, 1.0])
    np.testing.assert_allclose(alpha, [0.0, -math.pi])  # straight behind wraps to -π


def test_wheel_speeds():
    left, right = wheel_speeds([0.5, 0.0], [1.0, 2.0], 0.3)
    np.testing.assert_allclose(left, [0.35, -0.3])
    np.testing.assert_allclose(right, [0.65, 0.3])
    with pytest.raises(ValueError, match="broadcast"):
        wheel_speeds([1.0, 2.0], [1.0, 2.0, 3.0], 0.3)
