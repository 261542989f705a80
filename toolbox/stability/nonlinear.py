"""Nonlinear gain maps: the closed loop simulated over a gain box, beside the linear verdict.

The linear maps (:mod:`toolbox.stability.maps`) say where a linearised loop is stable. A
nonlinear map asks the simulator the question the linear map stands for: from rest, with the
goal ``distance`` away at each of several bearings from the initial heading, does the robot
reach its goal (SPEC's goal tolerance) within ``t_max``? Every grid point and heading is one
run of :func:`toolbox.sweep.sweep` (metrics only); a cell *reaches* when every heading does.
:func:`agreement` compares such a map with a linear one cell by cell.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.controllers import analysed_law
from toolbox.params import RobotParams, gain_box
from toolbox.stability.maps import LABELS, StabilityMap
from toolbox.stability.runs import standard_scenario

__all__ = ["HEADINGS", "NonlinearMap", "agreement", "nonlinear_map"]

#: Bearings of the goal from the initial heading [deg]: ahead, beside, behind.
HEADINGS = (0.0, 90.0, 180.0)


@dataclass(frozen=True)
class NonlinearMap:
    """Which gain points of a box bring the robot to its goal, from several headings.

    Attributes
    ----------
    controller, x_name, y_name : str
        The law (``p``, ``pid``, ``pp_seed``, ``pp_curvature``) and the two gains.
    x, y : ndarray
        Grid axes.
    reached : ndarray of bool, shape (len(y), len(x), len(headings))
        The run from each heading reached the goal within ``t_max``.
    time_to_goal : ndarray, shape (len(y), len(x), len(headings))
        When it did [s] (``inf`` where not).
    headings : tuple of float
        Bearings of the goal from the initial heading [deg].
    distance, t_max : float
        Distance to the goal [m] and time limit [s].
    seconds : float
        Wall time of the sweep [s] (not deterministic).
    """

    controller: str
    x_name: str
    y_name: str
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    reached: NDArray[np.bool_]
    time_to_goal: NDArray[np.float64]
    headings: tuple[float, ...]
    distance: float
    t_max: float
    seconds: float

    @property
    def stable(self) -> NDArray[np.bool_]:
        """Cells whose runs reached the goal from every heading, shape (len(y), len(x))."""
        return np.asarray(np.all(self.reached, axis=-1))

    def as_map(self) -> StabilityMap:
        """The map as a :class:`StabilityMap`, for :func:`toolbox.plotting.plot_stability_map`.

        The measure is the share of headings that did *not* reach the goal (0 where all
        did); the verdict is the boundary.

        Returns
        -------
        StabilityMap
            The same grid, ``stable`` where every heading reached the goal.
        """
        label = self.controller.replace("_", " ")
        return StabilityMap(
            self.x_name,
            self.y_name,
            self.x,
            self.y,
            np.asarray(1.0 - self.reached.mean(axis=-1), dtype=float),
            self.stable,
            f"{label}: nonlinear, goal reached from {len(self.headings)} headings",
            LABELS.get(self.x_name, self.x_name),
            LABELS.get(self.y_name, self.y_name),
            self.defaults,
            measure_label="share of headings not reaching the goal [-]",
        )

    @property
    def defaults(self) -> tuple[float, float]:
        """SPEC's defaults of the two gains (the marker of the map)."""
        defaults = analysed_law(self.controller).params()
        return (getattr(defaults, self.x_name), getattr(defaults, self.y_name))


def nonlinear_map(
    controller: str,
    x_name: str,
    y_name: str,
    *,
    n: int = 100,
    headings: Sequence[float] = HEADINGS,
    distance: float = 3.0,
    t_max: float = 30.0,
    workers: int = 1,
    dask: str | None = None,
    progress: Callable[[int], object] | None = None,
    robot: RobotParams | None = None,
) -> NonlinearMap:
    """Simulate the closed loop over an ``n x n`` grid of two gains of SPEC's box.

    Parameters
    ----------
    controller : {"p", "pid", "pp_seed", "pp_curvature"} or str
        An analysed law (:func:`toolbox.controllers.analysed_laws`, a controller registered
        at run time among them); every other gain at its SPEC default.
    x_name, y_name : str
        Two ranged gains of its parameter class (a ``ValueError`` names the allowed ones).
    n : int
        Grid points per axis.
    headings : sequence of float
        Bearings of the goal from the initial heading [deg].
    distance : float
        Distance to the goal [m].
    t_max : float
        Time limit of each run [s].
    workers, dask, progress : as for :func:`toolbox.sweep.sweep`
        As :func:`toolbox.sweep.sweep`.
    robot : RobotParams, optional
        The robot simulated; SPEC's when omitted.

    Returns
    -------
    NonlinearMap
        Whether, and how fast, each grid point reached the goal from each heading.

    Examples
    --------
    >>> m = nonlinear_map("p", "kp_lin", "kp_ang", n=3, headings=(0.0,), t_max=20.0)
    >>> m.x, m.stable[0]  # Kp_lin = 0.1 1/s closes 3 m too slowly for 20 s
    (array([0.1 , 2.55, 5.  ]), array([False,  True,  True]))
    """
    from toolbox.sweep import RunSpec, sweep

    law = analysed_law(controller)
    name, fixed = law.controller, dict[str, Any](law.fixed)
    box = gain_box(law.cls.params_type, x_name, y_name)
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ValueError(f"nonlinear_map: n must be an integer >= 2, got {n!r}")
    headings = tuple(float(h) for h in headings)
    if not headings:
        raise ValueError("nonlinear_map: headings must not be empty")
    x = np.linspace(*box[x_name], n)
    y = np.linspace(*box[y_name], n)
    worlds = [standard_scenario(distance, h, t_max) for h in headings]
    specs = [
        RunSpec(world, name, gains={**fixed, x_name: float(xv), y_name: float(yv)})
        for yv in y
        for xv in x
        for world in worlds
    ]
    result = sweep(
        specs, workers=workers, dask=dask, batch_size=1024, progress=progress, robot=robot
    )
    shape = (n, n, len(headings))
    return NonlinearMap(
        controller=controller,
        x_name=x_name,
        y_name=y_name,
        x=x,
        y=y,
        reached=(result.metrics["outcome"] == "goal").reshape(shape),
        time_to_goal=np.asarray(result.metrics["time_to_goal_s"], dtype=float).reshape(shape),
        headings=headings,
        distance=float(distance),
        t_max=float(t_max),
        seconds=result.seconds,
    )


def agreement(nonlinear: NonlinearMap, linear: StabilityMap) -> dict[str, float]:
    """Cell-by-cell agreement of a nonlinear map with a linear one on the same grid.

    Parameters
    ----------
    nonlinear : NonlinearMap
        The simulated verdict (goal reached from every heading).
    linear : StabilityMap
        The linear verdict (``stable``) over the same gains and grid.

    Returns
    -------
    dict
        ``agree`` (share of cells with the same verdict), ``linear_only`` (linear stable, a
        run failed), ``nonlinear_only`` (linear unstable, every run reached), and the shares
        stable in each.
    """
    if (nonlinear.x_name, nonlinear.y_name) != (linear.x_name, linear.y_name) or not (
        np.allclose(nonlinear.x, linear.x) and np.allclose(nonlinear.y, linear.y)
    ):
        raise ValueError("agreement: the two maps must share their gains and grid")
    a, b = nonlinear.stable, np.asarray(linear.stable, dtype=bool)
    return {
        "cells": float(a.size),
        "agree": float(np.mean(a == b)),
        "linear_only": float(np.mean(b & ~a)),
        "nonlinear_only": float(np.mean(a & ~b)),
        "stable_linear": float(np.mean(b)),
        "stable_nonlinear": float(np.mean(a)),
    }
