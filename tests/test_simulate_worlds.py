"""Geometry as data: the tick's Functions hold no world, the collision check is a kernel.

Worlds of any size run on Functions built once per controller, filter and backend; the
clearance and the LiDAR are checked against brute force on large worlds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests import references
from toolbox import kernels
from toolbox.avoidance import VFH
from toolbox.cache import cache_keys
from toolbox.controllers import PIDController
from toolbox.params import LidarParams, RobotParams, SimParams
from toolbox.sensors import lidar_scan
from toolbox.simulate import simulate
from toolbox.world import Scenario, clearance


def forest(n: int, seed: int, half: float = 100.0) -> np.ndarray:
    """``n`` random circles in a square of side ``2 half``, none within 1 m of the origin."""
    rng = np.random.default_rng(seed)
    c = np.column_stack(
        [rng.uniform(-half, half, n), rng.uniform(-half, half, n), rng.uniform(0.1, 0.3, n)]
    )
    return c[np.hypot(c[:, 0], c[:, 1]) - c[:, 2] > 1.0]


def brute_clearance(points: np.ndarray, circles: np.ndarray, radius: float) -> np.ndarray:
    """Each point against every circle: the nearest surface, less the disc's radius."""
    real = circles[circles[:, 2] > 0]
    out = np.full(points.shape[0], math.inf)
    for i, (x, y) in enumerate(points[:, :2]):
        if real.size:
            out[i] = (np.sqrt((real[:, 0] - x) ** 2 + (real[:, 1] - y) ** 2) - real[:, 2]).min()
    return out - radius


def test_the_clearance_kernel_agrees_with_brute_force_on_a_large_world():
    rng = np.random.default_rng(3)
    worlds = np.zeros((3, 10_000, 3))  # three worlds, the last two padded with radius 0
    for w, m in enumerate((10_000, 6_000, 0)):
        if m:
            worlds[w, :m] = forest(m + 200, w)[:m]
    points = np.column_stack([rng.uniform(-100, 100, 400), rng.uniform(-100, 100, 400)])
    points[:50] = worlds[0, :50, :2] + 0.05  # inside circles: collisions
    world = rng.integers(0, 3, 400)
    world[:50] = 0
    radius = rng.uniform(0.1, 0.3, 400)
    got = kernels.clearances(points, worlds, world, radius)
    expected = np.array(
        [brute_clearance(points[i : i + 1], worlds[world[i]], radius[i])[0] for i in range(400)]
    )
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert np.isinf(got[world == 2]).all()  # nothing but padding: no circle to meet
    assert (got[:50] < 0).all()
    # The numpy reference of the library, term by term the same arithmetic: equal bits.
    for w in range(3):
        sel = world == w
        np.testing.assert_array_equal(got[sel], clearance(points[sel], worlds[w], radius[sel]))


def brute_ranges(pose: np.ndarray, circles: np.ndarray, params: LidarParams) -> np.ndarray:
    """Each ray against every circle: the nearest intersection ahead, clipped as SPEC §5."""
    out = np.empty((pose.shape[0], params.n_rays))
    for i, (x, y, th) in enumerate(pose):
        for k, phi in enumerate(params.angles):
            ux, uy = math.cos(th + phi), math.sin(th + phi)
            wx, wy = circles[:, 0] - x, circles[:, 1] - y
            along = wx * ux + wy * uy
            disc = circles[:, 2] ** 2 - (wx * wx + wy * wy - along**2)
            t = along - np.sqrt(np.maximum(disc, 0.0))
            hit = (disc >= 0) & (t >= 0)
            near = t[hit].min() if hit.any() else math.inf
            out[i, k] = params.range_max if near > params.range_max else max(near, params.range_min)
    return out


def test_the_lidar_agrees_with_brute_force_on_a_large_world():
    circles = forest(20_000, 5, half=60.0)
    rng = np.random.default_rng(7)
    pose = np.column_stack(
        [rng.uniform(-50, 50, 12), rng.uniform(-50, 50, 12), rng.uniform(-math.pi, math.pi, 12)]
    )
    # Poses free of the circles (a sensor inside one reads range_min everywhere).
    pose = pose[clearance(pose, circles, 0.0) > 0.05]
    params = LidarParams()
    scan = lidar_scan(pose, circles, params)
    expected = brute_ranges(pose, circles, params)
    # Tangent rays may tip either way by round-off; every other ray agrees to 1e-9 m.
    close = np.isclose(scan.ranges, expected, rtol=0, atol=1e-9)
    assert close.mean() > 0.995, close.mean()
    assert (~scan.no_return).sum() > 10 * pose.shape[0]  # a dense world is seen


def _straight_into(obstacle_x: float) -> Scenario:
    return Scenario(
        name="wall",
        start=[0.0, 0.0, 0.0],
        goal=[10.0, 0.0],
        obstacles=[[obstacle_x, 0.0, 0.5], [obstacle_x, 30.0, 0.5]],
        t_max=20.0,
    )


def test_a_collision_ends_the_run_on_the_tick_its_state_overlaps():
    r = simulate(_straight_into(3.0), PIDController())
    assert r.outcome.tolist() == ["collision"]
    gaps = brute_clearance(r.states[:, 0], r.obstacles, RobotParams().robot_radius)
    first = int(np.flatnonzero(gaps < 0)[0])
    assert int(r.end_tick[0]) == first
    assert (gaps[:first] >= 0).all()


def test_a_new_obstacle_count_compiles_nothing(monkeypatch):
    from toolbox.simulate import tick

    compiled = []
    real = tick.compile_function

    def counting(function, **kwargs):
        compiled.append(function.name())
        return real(function, **kwargs)

    monkeypatch.setattr(tick, "compile_function", counting)
    sim = SimParams(record_scans=False)
    simulate(_straight_into(3.0), PIDController(), VFH(), sim=sim)  # builds what it needs
    keys = set(cache_keys("tick"))
    signatures = len(kernels._clearances.signatures)
    compiled.clear()
    one_more = Scenario(
        name="wall3",
        start=[0.0, 0.0, 0.0],
        goal=[10.0, 0.0],
        obstacles=[[3.0, 0.0, 0.5], [3.0, 30.0, 0.5], [5.0, 30.0, 0.5]],
        t_max=20.0,
    )
    big = Scenario(
        name="forest",
        start=[0.0, 0.0, 0.0],
        goal=[1000.0, 0.0],
        obstacles=forest(10_000, 0),
        t_max=0.1,
    )
    for world in (one_more, big):
        r = simulate(world, PIDController(), VFH(), sim=sim)
        assert r.tick_seconds.size >= 1  # its first tick ran
    assert compiled == []
    assert set(cache_keys("tick")) == keys  # no new tick Functions for a new world
    assert len(kernels._clearances.signatures) == signatures  # nor a new kernel type


@pytest.mark.parametrize("compiled", [True, False])
def test_a_batch_of_worlds_collides_as_each_world_alone(compiled, monkeypatch):
    # Per-robot worlds, compacted as robots end: each robot reads its own world's circles,
    # with the clearance kernel and with its numpy reference.
    if not compiled:
        references.install(monkeypatch)
    worlds = [_straight_into(x) for x in (2.0, 3.0, 4.0)]
    batch = simulate(worlds, PIDController(), sim=SimParams(record_scans=False))
    alone = [simulate(w, PIDController(), sim=SimParams(record_scans=False)) for w in worlds]
    assert batch.outcome.tolist() == ["collision"] * 3
    assert batch.end_tick.tolist() == [int(r.end_tick[0]) for r in alone]
    assert len(set(batch.end_tick.tolist())) == 3
