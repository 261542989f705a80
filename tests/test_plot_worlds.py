"""Figures and animations of SPEC §9's worlds: polygons, walls, maps, movers, other robots."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import to_rgba
from matplotlib.image import AxesImage
from matplotlib.patches import Circle, Polygon

from toolbox import PIDController, simulate
from toolbox.plotting import plot_run
from toolbox.plotting.animation import animate_run
from toolbox.world import load_scenario


def _patches(fig, kind):
    return [p for p in fig.axes[0].patches if type(p) is kind]


def test_a_world_of_circles_draws_what_it_drew():
    world = load_scenario("slalom")
    fig = plot_run(simulate(world, PIDController()))
    assert not [a for a in fig.axes[0].get_children() if isinstance(a, AxesImage)]
    assert _patches(fig, Polygon) == []
    # The obstacles and the robot's final disc, nothing more.
    assert len(_patches(fig, Circle)) == len(world.obstacles) + 1


def test_maps_polygons_and_walls_are_drawn():
    office = load_scenario("office")
    fig = plot_run(simulate(office, PIDController()))
    images = [a for a in fig.axes[0].get_children() if isinstance(a, AxesImage)]
    assert len(images) == 1
    np.testing.assert_array_equal(
        ~np.isnan(images[0].get_array().filled(np.nan)), office.grid.blocked
    )
    polygons = load_scenario("polygons")
    fig = plot_run(simulate(polygons, PIDController()))
    drawn = [p.get_xy()[:-1] for p in _patches(fig, Polygon)]  # closed: the first point again
    assert [d.tolist() for d in drawn] == [p.tolist() for p in polygons.polygons]
    swap = load_scenario("swap")
    fig = plot_run(simulate(swap, PIDController()))
    # Four thick walls: a rectangle and two round ends each.
    assert len(_patches(fig, Polygon)) == 4


def test_the_animation_moves_movers_and_other_robots():
    world = load_scenario("corridor_crossing")
    run = simulate(world, PIDController())
    anim = animate_run(run, stride=25)
    ax = anim.figure.axes[0]
    movers = [p for p in ax.patches if isinstance(p, Circle) and p.radius == 0.25]
    assert len(movers) == 2
    anim._func(3)  # the fourth frame: tick 75
    for patch, m in zip(movers, world.movers, strict=True):
        np.testing.assert_allclose(patch.center, m.circle(75 * run.dt)[:2])
    swap = simulate(load_scenario("swap"), PIDController())
    anim = animate_run(swap, stride=25, robots=[0])
    c5 = to_rgba("C5")
    others = [p for p in anim.figure.axes[0].patches if p.get_edgecolor() == c5]
    assert len(others) == 3
    anim._func(1)  # tick 25
    centres = sorted(tuple(np.round(p.center, 6)) for p in others)
    want = sorted(
        tuple(np.round(swap.states[min(25, swap.end_tick[j]), j, :2], 6)) for j in (1, 2, 3)
    )
    assert centres == want
