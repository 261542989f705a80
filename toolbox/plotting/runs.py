"""Figures: each ``plot_*(data, ax=None)`` returns a Figure; nothing here shows or saves."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from toolbox.geometry import tracking_errors
from toolbox.plotting.base import figure_axes
from toolbox.simulate import RunResult

__all__ = ["plot_obstacles", "plot_run", "plot_runs_grid", "plot_tracking_errors"]


def plot_obstacles(obstacles: np.ndarray, ax: Axes, **style: Any) -> None:
    """Draw circles ``[x, y, radius]`` (radius 0 is padding) on ``ax``.

    Parameters
    ----------
    obstacles : ndarray, shape (m, 3)
        Circles ``[x, y, radius]`` [m].
    ax : matplotlib Axes
        Where to draw.
    **style
        Keyword arguments of :class:`matplotlib.patches.Circle` (colour, alpha, ...).
    """
    kw = {"facecolor": "0.55", "edgecolor": "0.25", "linewidth": 0.8} | style
    for x, y, r in np.asarray(obstacles).reshape(-1, 3):
        if r > 0:
            ax.add_patch(Circle((x, y), r, **kw))


def plot_run(
    result: RunResult,
    robot: int = 0,
    ax: Axes | None = None,
    *,
    scan: bool = True,
    title: str | None = None,
) -> Figure:
    """World, obstacles, path, start, goal and final LiDAR scan of one robot's run.

    Parameters
    ----------
    result : RunResult
        A simulation result.
    robot : int
        Which robot of the batch.
    ax : matplotlib Axes, optional
        Where to draw; a new figure when omitted.
    scan : bool
        Draw the final scan's returns.
    title : str, optional
        Axes title; scenario, controller, filter and outcome when omitted.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on: that of ``ax`` when given, else a new one.
    """
    fig, ax = figure_axes(ax, (6.0, 5.0))
    one = result.robot(robot)
    plot_obstacles(one.obstacles[0] if one.obstacles.ndim == 3 else one.obstacles, ax)
    xy = one.states[:, 0, :2]
    ax.plot(xy[:, 0], xy[:, 1], color="C0", linewidth=1.6, label="path")
    if scan:
        pts = one.final_scan.points[0][~one.final_scan.no_return[0]]
        if pts.size:
            ax.scatter(pts[:, 0], pts[:, 1], s=6, color="C3", label="final scan", zorder=3)
    ax.plot(*xy[0], marker="o", color="C2", linestyle="none", label="start")
    ax.plot(*one.goals[0], marker="*", markersize=12, color="C1", linestyle="none", label="goal")
    ax.add_patch(Circle(tuple(xy[-1]), float(one.robot_radius[0]), fill=False, edgecolor="C0"))
    # Shared axes (a grid of runs) cannot adjust their data limits to the aspect.
    shared = len(ax.get_shared_x_axes().get_siblings(ax)) > 1
    ax.set_aspect("equal", adjustable="box" if shared else "datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, linewidth=0.4, alpha=0.6)
    ax.set_title(
        title
        or f"{one.scenario_names[0]}: {one.controller}/{one.filter}, {one.outcome[0]} "
        f"at {one.end_time[0]:.2f} s"
    )
    ax.legend(loc="best", fontsize="small")
    return fig


def plot_runs_grid(
    results: dict[tuple[str, str], RunResult], rows: list[str], cols: list[str], title: str = ""
) -> Figure:
    """A grid of single-robot runs: ``results[(row, col)]`` in row ``row``, column ``col``.

    Parameters
    ----------
    results : dict
        Runs keyed by (row label, column label).
    rows, cols : list of str
        Row and column labels in order.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure.
    """
    fig = Figure(figsize=(3.4 * len(cols), 2.4 * len(rows) + 0.6), layout="constrained")
    axes = fig.subplots(len(rows), len(cols), squeeze=False, sharex=True, sharey=True)
    for i, r in enumerate(rows):
        for j, c in enumerate(cols):
            ax = axes[i, j]
            res = results[(r, c)]
            plot_run(res, ax=ax, scan=False, title=f"{r} / {c}: {res.outcome[0]}")
            ax.get_legend().remove()
            ax.title.set_fontsize("small")
            if i < len(rows) - 1:
                ax.set_xlabel("")
            if j:
                ax.set_ylabel("")
    if title:
        fig.suptitle(title)
    return fig


def plot_tracking_errors(results: Mapping[str, RunResult], title: str = "") -> Figure:
    """Distance to the goal and heading error against time, one line per run (robot 0).

    Parameters
    ----------
    results : mapping of str to RunResult
        Runs by label (the legend's entries, in order).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure: distance d [m] on top, heading error α [deg] below, against t [s].
    """
    fig = Figure(figsize=(9.0, 5.0), layout="constrained")
    ax_d, ax_a = fig.subplots(2, 1, sharex=True)
    for name, res in results.items():
        one = res.robot(0)
        d, alpha = tracking_errors(one.states[:, 0], one.goals)
        ax_d.plot(one.t, d, label=name)
        ax_a.plot(one.t, np.degrees(alpha), label=name)
    ax_d.set_ylabel("distance to goal d [m]")
    ax_a.set_ylabel("heading error α [deg]")
    ax_a.set_xlabel("time t [s]")
    for ax in (ax_d, ax_a):
        ax.grid(True, linewidth=0.4, alpha=0.6)
    ax_d.legend(title="controller", fontsize="small")
    if title:
        fig.suptitle(title)
    return fig
