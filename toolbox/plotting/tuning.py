"""Figures of gain tuning: the optimiser's convergence, and the tuned point on a stability map."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from numpy.typing import ArrayLike

from toolbox.plotting.base import figure_axes
from toolbox.plotting.linear import plot_stability_map
from toolbox.stability.maps import StabilityMap

__all__ = ["plot_convergence", "plot_tuned_point"]


def plot_convergence(
    histories: Mapping[str, ArrayLike],
    label: str = "objective",
    ax: Axes | None = None,
    baselines: Mapping[str, float] | None = None,
) -> Figure:
    """The best objective found so far after each population, one line per tuning.

    Parameters
    ----------
    histories : mapping of str to array_like, shape (G + 1,)
        Per tuning (a controller, say), the best cost after the first population and after
        each generation (:attr:`toolbox.tune.TuneResult.history`).
    label : str
        The objective with its unit, for the y axis (``"mean time to goal [s]"``).
    ax : matplotlib Axes, optional
        Where to draw.
    baselines : mapping of str to float, optional
        Per tuning, a reference cost (SPEC's defaults) drawn as a dashed line of its colour.

    Returns
    -------
    matplotlib.figure.Figure
        Generation on x (0: the first population), the objective on a log scale on y.

    Examples
    --------
    >>> fig = plot_convergence({"p": [300.0, 120.0, 40.0]}, "mean cost [s]")
    >>> fig.axes[0].get_xlabel(), len(fig.axes[0].lines)
    ('generation (0: first population)', 1)
    """
    fig, ax = figure_axes(ax, (6.0, 4.0))
    for name, history in histories.items():
        h = np.asarray(history, dtype=float)
        (line,) = ax.plot(np.arange(h.size), h, marker="o", label=name)
        if baselines is not None and name in baselines:
            ax.axhline(
                baselines[name],
                color=line.get_color(),
                linestyle="--",
                linewidth=1.0,
                label=f"{name}: SPEC defaults",
            )
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_yscale("log")
    ax.set_xlabel("generation (0: first population)")
    ax.set_ylabel(f"best {label}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return fig


def plot_tuned_point(
    data: StabilityMap, point: tuple[float, float], ax: Axes | None = None
) -> Figure:
    """A stability map (:func:`plot_stability_map`, SPEC's defaults starred) with a tuned point.

    Parameters
    ----------
    data : StabilityMap
        Over two gains, e.g. from :func:`toolbox.stability.law_map`.
    point : (float, float)
        The tuned values of the map's two gains, in the map's units.
    ax : matplotlib Axes, optional
        Where to draw.

    Returns
    -------
    matplotlib.figure.Figure
        The map with the tuned point as a white diamond.

    Examples
    --------
    >>> from toolbox.stability import law_map
    >>> fig = plot_tuned_point(law_map("p", "kp_lin", "kp_ang", n=5), (0.3, 0.6))
    >>> [t.get_text() for t in fig.axes[0].get_legend().get_texts()][-1]
    'tuned'
    """
    fig = plot_stability_map(data, ax)
    axes = fig.axes[0] if ax is None else ax
    axes.plot(
        *point,
        marker="D",
        markersize=9,
        color="white",
        markeredgecolor="k",
        linestyle="none",
        label="tuned",
    )
    axes.legend(loc="upper right", fontsize="small")
    return fig
