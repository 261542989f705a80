"""Shares of stability maps: by hand, and the robustness map's against the P law's condition."""

from __future__ import annotations

import numpy as np
import pytest

from toolbox.stability import StabilityMap, robustness_map


def _map(stable, exists=None):
    x, y = np.arange(2.0), np.arange(2.0)
    return StabilityMap(
        "x", "y", x, y, np.zeros((2, 2)), np.asarray(stable), "t", "x", "y", exists=exists
    )


def test_shares_of_a_loop_map_and_of_an_approach_map_by_hand():
    loop = _map([[True, False], [True, True]])
    assert loop.unstable_share == 0.25 and loop.no_equilibrium_share is None
    # Approach map: a point without equilibrium is not stable, and is not counted unstable.
    approach = _map([[True, False], [False, True]], exists=np.array([[True, True], [False, True]]))
    assert approach.unstable_share == 0.25 and approach.no_equilibrium_share == 0.25


def test_robustness_map_share_without_equilibrium_is_the_p_condition_on_the_grid():
    m = robustness_map("p", n=41)
    kk, bb = np.meshgrid(np.linspace(1.0, 20.0, 41), np.linspace(0.0, 1.0, 41))
    # P at Kp_lin = 0.8: an approach rate exists iff (k + β)² >= 4 k Kp_lin.
    gap = (kk + bb) ** 2 - 4 * kk * 0.8
    assert np.all(np.abs(gap) > 1e-9)  # no grid point on the boundary
    assert m.no_equilibrium_share == pytest.approx(np.mean(gap < 0), abs=1e-15)
    assert 0 < m.no_equilibrium_share < 1
