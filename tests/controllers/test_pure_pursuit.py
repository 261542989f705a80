"""Pure pursuit (10)-(11) in both steering modes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolbox.controllers import PurePursuit
from toolbox.params import PurePursuitParams


def command(params, d, alpha):
    ctrl = PurePursuit(params)
    # Robot at the origin heading -α, the target at distance d along +x: errors (d, α).
    cmd, _ = ctrl.step(np.array([[0.0, 0.0, -alpha, 0.0, 0.0]]), np.array([[d, 0.0]]), ctrl.init(1))
    return cmd[0]


@pytest.mark.parametrize(("d", "factor"), [(0.6, 1.0), (0.5, 1.0), (0.4999, 0.5), (0.1, 0.5)])
def test_speed_halved_inside_the_lookahead(d, factor):
    v, _ = command(PurePursuitParams(lookahead=0.5, kp=0.6), d, 0.0)
    assert v == pytest.approx(0.6 * d * factor)


def test_seed_steering_is_10_as_written():
    _, w = command(PurePursuitParams(lookahead=0.8, kp=1.0, steering="seed"), 3.0, 0.4)
    assert w == pytest.approx(2 * math.sin(0.4) / 0.8)


def test_curvature_steering_is_v_times_kappa():
    p = PurePursuitParams(lookahead=0.8, kp=1.0, steering="curvature")
    v, w = command(p, 3.0, 0.4)
    assert v == pytest.approx(3.0)
    assert w == pytest.approx(3.0 * 2 * math.sin(0.4) / 0.8)
    v, w = command(p, 0.3, -0.4)  # inside L_d: the halved speed enters ω too
    assert w == pytest.approx(0.15 * 2 * math.sin(-0.4) / 0.8)


def test_lookahead_property_per_robot():
    sets = [PurePursuitParams(lookahead=0.3), PurePursuitParams(lookahead=1.2)]
    assert PurePursuit(sets).lookahead.tolist() == [0.3, 1.2]
    assert PurePursuit().lookahead == 0.5


def test_a_batch_cannot_mix_steering_modes():
    with pytest.raises(ValueError, match="steering must be the same for the whole batch"):
        PurePursuit([PurePursuitParams(steering="seed"), PurePursuitParams(steering="curvature")])
