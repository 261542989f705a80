"""The proportional controller at hand-computed points (SPEC §3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolbox.controllers import PController
from toolbox.params import PParams


@pytest.mark.parametrize(
    ("pose", "target", "want"),
    [
        # d = 5, α = atan2(4, 3) = 0.9273
        ((0.0, 0.0, 0.0), (3.0, 4.0), (0.8 * 5.0, 2.5 * math.atan2(4, 3))),
        # goal straight behind: α wraps to -π (our wrap is [-π, π))
        ((1.0, 1.0, 0.0), (0.0, 1.0), (0.8 * 1.0, 2.5 * -math.pi)),
        # heading 170°, goal at -170° bearing: α = +20°, not -340°
        (
            (0.0, 0.0, math.radians(170)),
            (math.cos(math.radians(-170)), math.sin(math.radians(-170))),
            (0.8, 2.5 * math.radians(20)),
        ),
        ((2.0, -1.0, 1.0), (2.0, -1.0), (0.0, 2.5 * -1.0)),  # at the target: α = atan2(0, 0) - θ
    ],
)
def test_p_law(pose, target, want):
    ctrl = PController()
    state = np.array([[*pose, 0.3, -0.2]])
    cmd, _ = ctrl.step(state, np.array([target]), ctrl.init(1))
    assert cmd[0] == pytest.approx(want, abs=1e-12)


def test_gains_scale_the_law():
    ctrl = PController(PParams(kp_lin=2.0, kp_ang=4.0))
    cmd, _ = ctrl.step(np.zeros((1, 5)), np.array([[0.0, 1.5]]), ctrl.init(1))
    assert cmd[0] == pytest.approx([3.0, 4.0 * math.pi / 2])
