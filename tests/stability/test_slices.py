"""A slice's value at the default gain, by hand and against the characteristic polynomial."""

from __future__ import annotations

import numpy as np
import pytest

from toolbox.stability import Slice, pid_slices


def test_at_default_interpolates_between_grid_points():
    s = Slice(
        "g",
        "g [-]",
        np.array([0.0, 1.0, 2.0]),
        np.array([0.0, -1.0, -4.0]),
        np.array([0.0, -0.5, -2.0]),
        1.5,
        "linear",
    )
    assert s.at_default() == (-2.5, -1.25)


def test_at_default_of_the_angular_kp_slice_is_the_slowest_mode_at_the_defaults():
    kp = next(s for s in pid_slices("angular", n=401) if s.name == "kp_ang")
    # s³ + (k + β + k Kd) s² + k Kp s + k Ki at the defaults Kp 2.5, Ki 0.03, Kd 0.2.
    roots = np.roots([1.0, 5.1 + 5.0 * 0.2, 5.0 * 2.5, 5.0 * 0.03])
    cont, disc = kp.at_default()
    # Linear interpolation on a grid of spacing 7.5/400 near a smooth curve.
    assert cont == pytest.approx(np.max(roots.real), abs=1e-4)
    assert disc == pytest.approx(cont, abs=2e-3)  # the sampled loop's slow mode barely moves
