"""The ``qp`` filter against moving returns: what ``QPParams.obstacle_speed`` buys, measured.

A mover of radius 0.25 m crosses the robot's way (PID from (0, 0) to (8, 0)) at a seeded
place and phase. The measure is the robot's own speed toward the mover at a contact
(``v cos`` of the bearing): a LiDAR-only filter cannot stop an obstacle that runs into a
robot braking or at rest, but with the margin for the mover's speed it must not drive into
one itself.
"""

from __future__ import annotations

import numpy as np
import pytest

from toolbox import PIDController, simulate
from toolbox.avoidance import SafetyFilter
from toolbox.params import QPParams, RobotParams
from toolbox.shapes import Mover, mover_circles
from toolbox.world import Scenario

SEEDS = range(32)
#: The bound the filter is told [m/s].
BOUND = 0.5


def crossing(seed: int, speed: float) -> Scenario:
    rng = np.random.default_rng(seed)
    x = rng.uniform(2.5, 5.5)
    side = rng.choice([-1.0, 1.0])
    y0 = side * rng.uniform(1.0, 4.0)
    mover = Mover(0.25, [[x, y0], [x, -side * 4.0]], speed, "bounce")
    return Scenario(
        name=f"crossing-{seed}", start=[0, 0, 0], goal=[8, 0], movers=[mover], t_max=40, seed=seed
    )


def contacts(speed: float, obstacle_speed: float) -> tuple[int, list[float]]:
    """Collisions over the seeds, and the robot's own speed toward the mover at each [m/s]."""
    worlds = [crossing(s, speed) for s in SEEDS]
    qp = SafetyFilter(QPParams(obstacle_speed=obstacle_speed))
    r = simulate(worlds, PIDController(), qp)
    closing = []
    for i in np.flatnonzero(r.outcome == "collision"):
        k = int(r.end_tick[i])
        x, y, theta, v, _ = r.states[k, i]
        cx, cy, _ = mover_circles(worlds[i].movers, k * r.dt)[0]
        bearing = np.arctan2(cy - y, cx - x) - theta
        # The contact is a real one: the discs overlap there.
        assert np.hypot(cx - x, cy - y) < 0.25 + RobotParams().robot_radius
        closing.append(float(v * np.cos(bearing)))
    return len(closing), closing


def test_the_margin_for_moving_returns_is_the_stated_sum():
    p = QPParams(obstacle_speed=BOUND)
    r = p.robot
    assert p.moving_margin == pytest.approx(BOUND * (0.1 + 0.02 + 1 / (r.k_act + r.beta_lin)))
    sigma = np.sin(np.pi / p.n_rays)
    # The derived margin grows by the moving term (through the sight range it grows a little
    # more: the margin solves m = σ (R + m + reach + v_max sight_time) + fixed + moving).
    grown = p.margin_m - QPParams().margin_m
    assert grown == pytest.approx(p.moving_margin / (1 - sigma))
    with pytest.raises(ValueError, match=r"obstacle_speed = 0\.5 m/s needs margin None"):
        QPParams(obstacle_speed=0.5, margin=0.1)
    with pytest.raises(ValueError, match="obstacle_speed"):
        QPParams(obstacle_speed=-1.0)


@pytest.mark.parametrize("speed", [0.3, BOUND])
def test_below_the_bound_the_robot_never_drives_into_a_mover(speed):
    n, closing = contacts(speed, BOUND)
    # Every contact is the mover's doing: the robot's own speed toward it is under a tenth
    # of the bound (measured: at most 0.03 m/s; a mover can still run into it).
    assert all(c < 0.1 * BOUND for c in closing), closing
    assert n < len(SEEDS) / 4


def test_without_the_margin_the_robot_drives_into_movers():
    # The reference that the measure can fail: qp's static claim (obstacle_speed 0) drives
    # into movers at 0.5 m/s (measured: up to 0.25 m/s toward them).
    _, closing = contacts(BOUND, 0.0)
    assert max(closing) > 0.1 * BOUND
