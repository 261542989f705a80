"""Figures of path tracking on the figure-eight: its curvature, the runs' paths, speed and error.

Every function takes runs of :func:`toolbox.simulate.simulate` (or the curve's parameters)
and returns a new Figure; nothing here computes a result, shows or saves.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from toolbox.plotting.runs import plot_obstacles
from toolbox.simulate import RunResult
from toolbox.trajectories import curvature, nearest_on_curve, speed_profile

__all__ = ["plot_curvature_profile", "plot_tracking_along", "plot_tracking_grid"]


def plot_curvature_profile(
    a: float = 2.0, b: float = 1.0, peak_t: Sequence[float] = (), title: str | None = None
) -> Figure:
    """Curvature of the figure-eight and the reference speed it gives, along one lap.

    Parameters
    ----------
    a, b : float
        Half-width and half-height of the lemniscate of Gerono [m] (SPEC (19)).
    peak_t : sequence of float
        Curve parameters [rad] of the curvature's peaks, marked with a line and a triangle.
    title : str, optional
        Axes title; a description of the figure when omitted.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure: curvature κ [1/m] against t [rad] on the left axis, the reference speed
        ``v_ref = v_nom / (1 + κ)`` [m/s] on the right one.

    Examples
    --------
    >>> fig = plot_curvature_profile(peak_t=[1.3])
    >>> ax, right = fig.axes
    >>> ax.get_ylabel(), right.get_ylabel()
    ('curvature κ [1/m]', 'reference speed v_ref [m/s]')
    """
    fig = Figure(figsize=(8.0, 3.6), layout="constrained")
    ax = fig.add_subplot()
    t = np.linspace(0.0, 2.0 * np.pi, 2001)
    kappa = curvature(t, a, b)
    ax.plot(t, kappa, color="C0", label="κ(t)")
    ax2 = ax.twinx()
    ax2.plot(t, speed_profile(kappa), color="C1", linestyle="--", label="v_ref(t)")
    ax2.set_ylabel("reference speed v_ref [m/s]")
    peaks = np.asarray(peak_t, dtype=float)
    if peaks.size:
        k_peak = curvature(peaks, a, b)
        for tp in peaks:
            ax.axvline(tp, color="C3", linewidth=0.8)
        ax.plot(peaks, k_peak, "v", color="C3", label=f"peaks, κ = {k_peak.max():.2f} 1/m")
    ax.plot([0.0, np.pi, 2 * np.pi], [0.0, 0.0, 0.0], "o", color="k", label="crossover, κ = 0")
    ax.set_xlabel("curve parameter t [rad]")
    ax.set_ylabel("curvature κ [1/m]")
    ax.grid(True, linewidth=0.4, alpha=0.6)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize="small", loc="upper right")
    ax.set_title(title or "The figure-eight: curvature and the reference speed along one lap")
    return fig


def plot_tracking_grid(
    runs: Mapping[str, RunResult], path: np.ndarray, title: str = "", cols: int = 3
) -> Figure:
    """Each run's path (robot 0) over the reference path and the obstacles, one axes a run.

    Parameters
    ----------
    runs : mapping of str to RunResult
        Runs by label, drawn in order, row by row.
    path : ndarray, shape (n, 2)
        The reference path [m], dashed grey under every run.
    title : str
        Figure title.
    cols : int
        Columns of the grid; the unused cells of the last row are hidden.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure; each axes titled ``<label>: <outcome> at <time> s``, in x [m], y [m].
    """
    names = list(runs)
    rows = max(math.ceil(len(names) / cols), 1)
    fig = Figure(figsize=(4.0 * cols, 2.4 * rows + 0.5), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True).ravel()
    path = np.asarray(path, dtype=float)
    for ax, name in zip(axes, names, strict=False):
        r = runs[name]
        end = int(r.end_tick[0])
        plot_obstacles(r.obstacles, ax)
        ax.plot(path[:, 0], path[:, 1], color="0.6", linestyle="--", linewidth=1.0, label="path")
        ax.plot(r.states[: end + 1, 0, 0], r.states[: end + 1, 0, 1], color="C0", linewidth=1.2)
        ax.set_title(f"{name}: {r.outcome[0]} at {r.end_time[0]:.1f} s", fontsize="small")
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, linewidth=0.4, alpha=0.5)
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    for ax in axes[::cols]:
        ax.set_ylabel("y [m]")
    for ax in axes[-cols:]:
        ax.set_xlabel("x [m]")
    if title:
        fig.suptitle(title)
    return fig


def plot_tracking_along(
    runs: Mapping[str, RunResult],
    a: float = 2.0,
    b: float = 1.0,
    laps: int = 2,
    waypoints: int = 200,
    title: str | None = None,
) -> Figure:
    """Speed against the reference profile, and the error to the curve, along the laps.

    Progress is the index of the run's look-ahead waypoint over ``waypoints`` (the curve
    parameter alone is ambiguous at the crossover, where both branches meet); the error is
    the distance to the continuous curve (:func:`toolbox.trajectories.nearest_on_curve`).

    Parameters
    ----------
    runs : mapping of str to RunResult
        Runs on the figure-eight by label (robot 0 of each).
    a, b : float
        Half-width and half-height of the lemniscate [m].
    laps : int
        Laps of the path, the extent of the reference speed drawn.
    waypoints : int
        Waypoints a lap.
    title : str, optional
        Figure title; a description when omitted.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure: speed v [m/s] on top (one line a run, then the dashed ``v_ref``),
        cross-track error [m] on a log scale below (one line a run).
    """
    fig = Figure(figsize=(9.0, 6.0), layout="constrained")
    ax_v, ax_e = fig.subplots(2, 1, sharex=True)
    for i, (name, r) in enumerate(runs.items()):
        end = int(r.end_tick[0])
        xy = r.states[1 : end + 1, 0, :2]
        error, _ = nearest_on_curve(xy, a, b)
        progress = r.target_index[:end, 0] / waypoints
        ax_v.plot(progress, r.states[1 : end + 1, 0, 3], color=f"C{i}", linewidth=1.0, label=name)
        ax_e.semilogy(progress, np.maximum(error, 1e-6), color=f"C{i}", linewidth=1.0, label=name)
    s = np.linspace(0.0, laps, 4001)
    ax_v.plot(
        s, speed_profile(curvature(2 * np.pi * s, a, b)), color="k", linestyle="--", label="v_ref"
    )
    ax_v.set_ylabel("speed v [m/s]")
    ax_e.set_ylabel("cross-track error [m]")
    ax_e.set_xlabel(f"laps (index of the look-ahead waypoint / {waypoints})")
    for ax in (ax_v, ax_e):
        ax.grid(True, linewidth=0.4, alpha=0.6)
    ax_v.legend(fontsize="small", ncol=4)
    fig.suptitle(
        title or "Speed against the reference profile, and the error to the curve, along the laps"
    )
    return fig
