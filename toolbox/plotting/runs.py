"""Figures: each ``plot_*(data, ax=None)`` returns a Figure; nothing here shows or saves."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon
from matplotlib.transforms import Affine2D

from toolbox.geometry import tracking_errors
from toolbox.plotting.base import figure_axes
from toolbox.shapes import mover_circles, unpack_world
from toolbox.simulate import RunResult

__all__ = [
    "MovingCircles",
    "plot_obstacles",
    "plot_run",
    "plot_runs_grid",
    "plot_shapes",
    "plot_tracking_errors",
]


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


def plot_shapes(result: RunResult, robot: int, ax: Axes) -> None:
    """Draw robot ``robot``'s polygons, walls and map (SPEC §9) on ``ax``; nothing if none.

    The map is an image of its solid cells (occupied and unknown) in its frame, the
    polygons and walls filled like the circles of :func:`plot_obstacles`.

    Parameters
    ----------
    result : RunResult
        A simulation result.
    robot : int
        Which robot of the batch (its world).
    ax : matplotlib Axes
        Where to draw.
    """
    if result.shapes is None or result.shape_world is None:
        return
    polygons, walls, blocked, frame = unpack_world(result.shapes, int(result.shape_world[robot]))
    kw = {"facecolor": "0.55", "edgecolor": "0.25", "linewidth": 0.8}
    if blocked is not None:
        x0, y0, yaw, res = (float(v) for v in frame)
        rows, cols = blocked.shape
        image = ax.imshow(
            np.where(blocked, 0.35, np.nan),
            cmap="gray",
            vmin=0.0,
            vmax=1.0,
            origin="lower",
            interpolation="nearest",
            extent=(x0, x0 + cols * res, y0, y0 + rows * res),
            zorder=0.5,
        )
        image.set_transform(Affine2D().rotate_around(x0, y0, yaw) + ax.transData)
    for ring in polygons:
        ax.add_patch(Polygon(ring, closed=True, **kw))
    for ax_, ay, bx, by, thickness in walls:
        if thickness <= 0:
            ax.plot([ax_, bx], [ay, by], color="0.25", linewidth=1.2)
            continue
        h = thickness / 2.0
        length = float(np.hypot(bx - ax_, by - ay))
        n = np.array([ay - by, bx - ax_]) / length * h if length else np.zeros(2)
        a, b = np.array([ax_, ay]), np.array([bx, by])
        ax.add_patch(Polygon([a + n, b + n, b - n, a - n], closed=True, **kw))
        for end in (a, b):
            ax.add_patch(Circle(tuple(end), h, **kw))


class MovingCircles:
    """The movers and the other robots of robot ``robot``'s world, drawn where they are.

    :meth:`at` moves them to tick ``k``: the movers where their paths put them at
    ``k dt``, the other robots of a world of several (SPEC §9) where they were then (a robot
    that ended stays where it stopped).

    Parameters
    ----------
    result : RunResult
        A simulation result.
    robot : int
        Which robot of the batch.
    ax : matplotlib Axes
        Where to draw.
    """

    def __init__(self, result: RunResult, robot: int, ax: Axes) -> None:
        self.result, self.robot = result, robot
        self.movers = () if result.movers is None else result.movers[robot]
        self.others: list[int] = []
        if result.fleet is not None:
            same = np.flatnonzero(result.fleet == result.fleet[robot])
            self.others = [int(j) for j in same if j != robot]
        style = {"facecolor": "C7", "edgecolor": "0.3", "alpha": 0.6, "linewidth": 0.8}
        self.mover_patches = [Circle((0.0, 0.0), m.radius, **style) for m in self.movers]
        self.robot_patches = [
            Circle(
                (0.0, 0.0),
                float(result.robot_radius[j]),
                facecolor="none",
                edgecolor="C5",
                linewidth=1.2,
            )
            for j in self.others
        ]
        for patch in self.mover_patches + self.robot_patches:
            ax.add_patch(patch)

    def at(self, k: int) -> None:
        """Place them at tick ``k``.

        Parameters
        ----------
        k : int
            Tick, ``0 <= k <= T``.
        """
        if self.movers:
            circles = mover_circles(self.movers, k * self.result.dt)
            for patch, (x, y, _) in zip(self.mover_patches, circles, strict=True):
                patch.center = (float(x), float(y))
        for patch, j in zip(self.robot_patches, self.others, strict=True):
            x, y = self.result.states[min(k, int(self.result.end_tick[j])), j, :2]
            patch.center = (float(x), float(y))


def plot_run(
    result: RunResult,
    robot: int = 0,
    ax: Axes | None = None,
    *,
    scan: bool = True,
    title: str | None = None,
) -> Figure:
    """World, obstacles, path, start, goal and final LiDAR scan of one robot's run.

    The world's polygons, walls and map are drawn too, and its movers and other robots
    where they were at the robot's end.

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
    plot_shapes(result, robot, ax)
    # The movers and the other robots where they were when this robot's run ended.
    MovingCircles(result, robot, ax).at(int(result.end_tick[robot]))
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
