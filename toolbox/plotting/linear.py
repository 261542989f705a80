"""Figures of the linear analysis: stability maps, slices, Bode, Nyquist, root loci, validation.

Every function takes a data object of :mod:`toolbox.stability` and an optional axes (or a
pair of axes for Bode) and returns the Figure; nothing here computes a result, shows or saves.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from toolbox.plotting.base import figure_axes
from toolbox.stability import LABELS, FrequencyData, Locus, Slice, StabilityMap, Validation

__all__ = [
    "plot_bode",
    "plot_bode_channels",
    "plot_dt_convergence",
    "plot_loci",
    "plot_locus",
    "plot_nyquist",
    "plot_nyquist_channels",
    "plot_slice",
    "plot_slices",
    "plot_stability_grid",
    "plot_stability_map",
    "plot_validation",
    "plot_validation_grid",
]

#: Colours of the run classes.
CLASS_COLOURS = {
    "converged": "tab:green",
    "overshooting": "tab:orange",
    "oscillating": "tab:purple",
    "diverged": "tab:red",
}


def plot_stability_map(data: StabilityMap, ax: Axes | None = None) -> Figure:
    """Heat map of a stability measure with the classifier's boundary drawn.

    The colour is the spectral abscissa [1/s] (blue stable, red unstable, white at zero); the
    black line is where the closed-form test changes its verdict; hatching marks where an
    approach map has no equilibrium (the distance loop is underdamped).

    Parameters
    ----------
    data : StabilityMap
        From :func:`toolbox.stability.pid_map`, :func:`~toolbox.stability.approach_map` or
        :func:`~toolbox.stability.robustness_map`.
    ax : matplotlib Axes, optional
        Where to draw.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on: that of ``ax`` when given, else a new one.

    Examples
    --------
    >>> from toolbox.stability import pid_map
    >>> fig = plot_stability_map(pid_map("linear", "kp_lin", "ki_lin", n=11))
    >>> fig.axes[0].get_xlabel(), fig.axes[0].get_ylabel()
    ('Kp_lin [1/s]', 'Ki_lin [1/s²]')
    """
    fig, ax = figure_axes(ax, (5.5, 4.5))
    z = np.ma.masked_invalid(data.measure)
    if z.count():
        lo, hi = float(z.min()), float(z.max())
        lo, hi = min(lo, -1e-9), max(hi, 1e-9)
        norm = TwoSlopeNorm(vmin=lo, vcenter=0.0, vmax=hi)
        mesh = ax.pcolormesh(data.x, data.y, z, cmap="RdBu_r", norm=norm, shading="auto")
        fig.colorbar(mesh, ax=ax, label=data.measure_label)
    stable = data.stable.astype(float)
    handles = []
    if 0.0 < stable.mean() < 1.0:
        ax.contour(data.x, data.y, stable, levels=[0.5], colors="k", linewidths=1.4)
        handles.append(Line2D([], [], color="k", linewidth=1.4, label="stability boundary"))
    if data.exists is not None and not data.exists.all():
        ax.contourf(
            data.x,
            data.y,
            (~data.exists).astype(float),
            levels=[0.5, 1.5],
            colors="none",
            hatches=["//"],
        )
        ax.contour(
            data.x,
            data.y,
            data.exists.astype(float),
            levels=[0.5],
            colors="0.3",
            linestyles="--",
            linewidths=1.0,
        )
    if data.marker is not None:
        ax.plot(
            *data.marker,
            marker="*",
            markersize=12,
            color="gold",
            markeredgecolor="k",
            linestyle="none",
            label="default",
        )
    if data.exists is not None and not data.exists.all():
        handles.append(Line2D([], [], color="0.3", linestyle="--", label="no equilibrium (//)"))
    ax.legend(
        handles=handles + ax.get_legend_handles_labels()[0], loc="upper right", fontsize="small"
    )
    ax.set_xlabel(data.x_label)
    ax.set_ylabel(data.y_label)
    ax.set_title(data.title, fontsize="medium")
    return fig


def plot_slice(data: Slice, ax: Axes | None = None) -> Figure:
    """Stability measure along one gain through the defaults, continuous and discrete.

    Parameters
    ----------
    data : Slice
        From :func:`toolbox.stability.pid_slices`.
    ax : matplotlib Axes, optional
        Where to draw.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on: that of ``ax`` when given, else a new one.

    Examples
    --------
    >>> from toolbox.stability import pid_slices
    >>> fig = plot_slice(pid_slices("angular", n=5)[0])
    >>> len(fig.axes[0].get_lines()), fig.axes[0].get_ylabel()
    (4, 'slowest mode Re λ [1/s]')
    """
    fig, ax = figure_axes(ax, (5.0, 3.5))
    ax.plot(data.values, data.continuous, label="continuous")
    ax.plot(data.values, data.discrete, linestyle="--", label="discrete, as implemented")
    ax.axhline(0.0, color="k", linewidth=0.8)
    ax.axvline(data.default, color="0.5", linestyle=":", label="default")
    ax.set_xlabel(data.label)
    ax.set_ylabel("slowest mode Re λ [1/s]")
    ax.set_title(f"{data.channel} channel", fontsize="medium")
    ax.grid(True, linewidth=0.4, alpha=0.6)
    ax.legend(fontsize="small")
    return fig


def plot_bode(data: Sequence[FrequencyData], ax: tuple[Axes, Axes] | None = None) -> Figure:
    """Bode magnitude and phase of ``L``, ``S`` and ``T`` for one or more loops.

    Parameters
    ----------
    data : sequence of FrequencyData
        From :func:`toolbox.stability.frequency_data` (say continuous and discrete).
    ax : pair of matplotlib Axes, optional
        Magnitude and phase axes.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on: that of ``ax`` when given, else a new one.

    Examples
    --------
    >>> import control
    >>> from toolbox.stability import frequency_data
    >>> fig = plot_bode([frequency_data(control.tf([1.0], [1.0, 1.0, 0.0]), "L", points=50)])
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['magnitude [dB]', 'phase of L [deg]']
    """
    if ax is None:
        fig = Figure(figsize=(7.0, 5.5), layout="constrained")
        ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    else:
        ax_m, ax_p = ax
        f = ax_m.figure
        assert isinstance(f, Figure)
        fig = f
    styles = ("-", "--", ":", "-.")
    for i, fd in enumerate(data):
        ls = styles[i % len(styles)]
        tag = "continuous" if fd.dt is None else f"dt = {fd.dt:g} s"
        for arr, name, colour in (
            (fd.loop, "L", "C0"),
            (fd.sensitivity, "S", "C1"),
            (fd.complementary, "T", "C2"),
        ):
            ax_m.semilogx(
                fd.omega, 20 * np.log10(np.abs(arr)), ls, color=colour, label=f"{name} ({tag})"
            )
        ax_p.semilogx(
            fd.omega, np.degrees(np.unwrap(np.angle(fd.loop))), ls, color="C0", label=f"L ({tag})"
        )
        if fd.margins is not None and np.isfinite(fd.margins.crossover_rad_s):
            ax_m.axvline(fd.margins.crossover_rad_s, color="0.6", linestyle=ls, linewidth=0.8)
    ax_m.axhline(0.0, color="k", linewidth=0.6)
    ax_p.axhline(-180.0, color="k", linewidth=0.6)
    ax_m.set_ylabel("magnitude [dB]")
    ax_p.set_ylabel("phase of L [deg]")
    ax_p.set_xlabel("frequency ω [rad/s]")
    ax_m.set_title(data[0].name if data else "", fontsize="medium")
    for a in (ax_m, ax_p):
        a.grid(True, which="both", linewidth=0.3, alpha=0.6)
    ax_m.legend(fontsize="x-small", ncol=2)
    ax_p.legend(fontsize="x-small")
    return fig


def plot_nyquist(data: Sequence[FrequencyData], ax: Axes | None = None) -> Figure:
    """Nyquist curves of loops (positive and mirrored negative frequencies) near -1.

    Loops with integrators start at infinity; the view is limited to the region around the
    critical point, where the margins are read.

    Parameters
    ----------
    data : sequence of FrequencyData
        Loops to draw.
    ax : matplotlib Axes, optional
        Where to draw.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on: that of ``ax`` when given, else a new one.

    Examples
    --------
    >>> import control
    >>> from toolbox.stability import frequency_data
    >>> fig = plot_nyquist([frequency_data(control.tf([1.0], [1.0, 1.0, 0.0]), "L", points=50)])
    >>> fig.axes[0].get_xlabel()
    'Re L [-]'
    """
    fig, ax = figure_axes(ax, (5.5, 5.0))
    for i, fd in enumerate(data):
        tag = "continuous" if fd.dt is None else f"dt = {fd.dt:g} s"
        colour = f"C{i}"
        ax.plot(fd.loop.real, fd.loop.imag, color=colour, label=f"{fd.name} ({tag})")
        ax.plot(fd.loop.real, -fd.loop.imag, color=colour, linestyle=":", linewidth=0.8)
    theta = np.linspace(0, 2 * np.pi, 200)
    ax.plot(-1 + np.cos(theta), np.sin(theta), color="0.7", linewidth=0.6)
    ax.plot(
        [-1], [0], marker="+", color="r", markersize=12, linestyle="none", label="critical point -1"
    )
    ax.set_xlim(-3.0, 1.0)
    ax.set_ylim(-2.5, 2.5)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L [-]")
    ax.set_ylabel("Im L [-]")
    ax.grid(True, linewidth=0.4, alpha=0.6)
    ax.legend(fontsize="x-small", loc="lower left")
    return fig


def plot_locus(data: Locus, ax: Axes | None = None) -> Figure:
    """Root locus against a parameter: poles coloured by the parameter's value.

    Parameters
    ----------
    data : Locus
        From :func:`toolbox.stability.parameter_loci`.
    ax : matplotlib Axes, optional
        Where to draw.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on: that of ``ax`` when given, else a new one.

    Examples
    --------
    >>> from toolbox.stability import parameter_loci
    >>> fig = plot_locus(parameter_loci(n=5)[0])
    >>> fig.axes[0].get_xlabel()
    'Re λ [1/s]'
    """
    fig, ax = figure_axes(ax, (5.5, 4.5))
    n = data.roots.shape[1]
    vals = np.repeat(data.values, n)
    sc = ax.scatter(
        data.roots.real.reshape(-1), data.roots.imag.reshape(-1), c=vals, s=4, cmap="viridis"
    )
    fig.colorbar(sc, ax=ax, label=data.label)
    j = int(np.argmin(np.abs(data.values - data.default)))
    ax.plot(
        data.roots[j].real,
        data.roots[j].imag,
        "x",
        color="r",
        markersize=8,
        linestyle="none",
        label=f"default ({data.default:g})",
    )
    ax.axvline(0.0, color="k", linewidth=0.8)
    ax.set_xlabel("Re λ [1/s]")
    ax.set_ylabel("Im λ [rad/s]")
    ax.set_title(f"{data.name} vs {data.parameter}", fontsize="medium")
    ax.grid(True, linewidth=0.4, alpha=0.6)
    ax.legend(fontsize="small")
    return fig


def plot_validation(
    data: Validation,
    background: StabilityMap | None = None,
    ax: Axes | None = None,
    *,
    x: str | None = None,
    y: str | None = None,
) -> Figure:
    """Nonlinear outcome of each gain point over the linear map of its box.

    Colour: the nonlinear class; filled marker: agrees with the linear prediction, open
    marker: disagrees; square: chosen near a predicted boundary.

    Parameters
    ----------
    data : Validation
        From :func:`toolbox.stability.validate`.
    background : StabilityMap, optional
        Drawn underneath (its axes should be ``x`` and ``y``).
    ax : matplotlib Axes, optional
        Where to draw.
    x, y : str, optional
        Gains on the axes; the first two of the box when omitted.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on: that of ``ax`` when given, else a new one.

    Examples
    --------
    >>> from toolbox.stability import validate
    >>> fig = plot_validation(validate("sm", n_spread=4, n_boundary=4, t_max=20.0), x="tol",
    ...                       y="tol")
    >>> fig.axes[0].get_xlabel()
    'tol'
    """
    fig, ax = figure_axes(ax, (6.5, 5.0))
    names = list(data.points)
    x = x or names[0]
    y = y or (names[1] if len(names) > 1 else names[0])
    if background is not None:
        plot_stability_map(background, ax=ax)
    px, py = data.points[x], data.points[y]
    if x == y:
        py = np.arange(px.size, dtype=float)
    for cls, colour in CLASS_COLOURS.items():
        for agree in (True, False):
            for near in (False, True):
                sel = (data.runs.cls == cls) & (data.agree == agree) & (data.near_boundary == near)
                if not sel.any():
                    continue
                ax.scatter(
                    px[sel],
                    py[sel],
                    s=22,
                    marker="s" if near else "o",
                    facecolors=colour if agree else "none",
                    edgecolors=colour,
                    linewidths=1.0,
                )
    handles = [
        Line2D([], [], marker="o", color=c, linestyle="none", label=k)
        for k, c in CLASS_COLOURS.items()
    ]
    handles += [
        Line2D(
            [],
            [],
            marker="o",
            color="0.3",
            markerfacecolor="none",
            linestyle="none",
            label="disagrees with prediction",
        ),
        Line2D([], [], marker="s", color="0.3", linestyle="none", label="near a boundary"),
    ]
    ax.legend(handles=handles, fontsize="x-small", loc="upper right", framealpha=0.8)
    ax.set_xlabel(LABELS.get(x, x))
    ax.set_ylabel(LABELS.get(y, y) if x != y else "run index [-]")
    ax.set_title(
        f"{data.controller}: nonlinear runs, agreement {100 * data.agreement:.0f} %",
        fontsize="medium",
    )
    return fig


def plot_bode_channels(data: Mapping[str, Sequence[FrequencyData]], title: str = "") -> Figure:
    """Bode of ``L``, ``S`` and ``T`` of a controller's loops, one column per channel.

    Parameters
    ----------
    data : mapping of str to sequence of FrequencyData
        Per channel (the column's name), its loops (say continuous and discrete), as
        :func:`plot_bode` takes them.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure: magnitude on top, phase below, the columns in ``data``'s order.

    Examples
    --------
    >>> import control
    >>> from toolbox.stability import frequency_data
    >>> fd = frequency_data(control.tf([1.0], [1.0, 1.0, 0.0]), "L", points=50)
    >>> fig = plot_bode_channels({"linear": [fd], "angular": [fd]})
    >>> len(fig.axes), fig.axes[2].get_ylabel()
    (4, 'phase of L [deg]')
    """
    n = max(len(data), 1)
    fig = Figure(figsize=(6.5 * n, 6.0), layout="constrained")
    axes = fig.subplots(2, n, squeeze=False, sharex="col")
    for j, loops in enumerate(data.values()):
        plot_bode(loops, ax=(axes[0, j], axes[1, j]))
    if title:
        fig.suptitle(title)
    return fig


def plot_nyquist_channels(data: Mapping[str, Sequence[FrequencyData]], title: str = "") -> Figure:
    """Nyquist curves side by side, one axes per channel, titled ``<channel> channel``.

    Parameters
    ----------
    data : mapping of str to sequence of FrequencyData
        Per channel, the loops to draw on its axes (see :func:`plot_nyquist`).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure, one axes per channel in ``data``'s order.

    Examples
    --------
    >>> import control
    >>> from toolbox.stability import frequency_data
    >>> fd = frequency_data(control.tf([1.0], [1.0, 1.0, 0.0]), "L", points=50)
    >>> fig = plot_nyquist_channels({"linear": [fd], "angular": [fd, fd]})
    >>> [ax.get_title() for ax in fig.axes]
    ['linear channel', 'angular channel']
    """
    n = max(len(data), 1)
    fig = Figure(figsize=(6.0 * n, 6.0), layout="constrained")
    axes = fig.subplots(1, n, squeeze=False)[0]
    for ax, (channel, loops) in zip(axes, data.items(), strict=False):
        plot_nyquist(loops, ax=ax)
        ax.set_title(f"{channel} channel", fontsize="medium")
    if title:
        fig.suptitle(title)
    return fig


def plot_loci(data: Sequence[Locus], title: str = "", cols: int = 3) -> Figure:
    """Several root loci on a grid of ``cols`` columns (see :func:`plot_locus`).

    Parameters
    ----------
    data : sequence of Locus
        From :func:`toolbox.stability.parameter_loci`.
    title : str
        Figure title.
    cols : int
        Columns of the grid; the unused cells of the last row are hidden.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure, one visible axes (with its colour bar) per locus.

    Examples
    --------
    >>> from toolbox.stability import parameter_loci
    >>> fig = plot_loci(parameter_loci(n=5)[:2], cols=3)
    >>> sum(ax.get_visible() and ax.get_xlabel() == "Re λ [1/s]" for ax in fig.axes)
    2
    """
    fig, axes = _grid(len(data), cols, (16.0 / 3.0, 4.5))
    for ax, locus in zip(axes, data, strict=True):
        plot_locus(locus, ax=ax)
    if title:
        fig.suptitle(title)
    return fig


#: The margins :func:`plot_dt_convergence` draws: key of the study, axis label.
CONVERGENCE_AXES = (
    ("phase_margin_deg", "phase margin [deg]"),
    ("delay_margin_s", "delay margin [s]"),
)


def plot_dt_convergence(
    data: Mapping[str, Mapping[str, Any]],
    title: str = "",
) -> Figure:
    """Discrete phase and delay margins against the sample time, the continuous ones dotted.

    Parameters
    ----------
    data : mapping of str to dict
        Per channel, a study of :func:`toolbox.stability.dt_convergence`: ``continuous``
        margins and ``discrete`` margins keyed by the sample time ``dt`` [s].
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure: phase margin [deg] and delay margin [s] against ``dt`` [s], log scale;
        per channel a line of the discrete values and a dotted level of the continuous one.

    Examples
    --------
    >>> from toolbox.params import PIDParams
    >>> from toolbox.stability import dt_convergence
    >>> fig = plot_dt_convergence({"angular": dt_convergence(PIDParams(), "angular", [0.02])})
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['phase margin [deg]', 'delay margin [s]']
    """
    fig = Figure(figsize=(11.0, 4.2), layout="constrained")
    axes = fig.subplots(1, len(CONVERGENCE_AXES))
    for ax, (key, label) in zip(axes, CONVERGENCE_AXES, strict=True):
        for channel, study in data.items():
            dts = sorted(study["discrete"], reverse=True)
            values = [study["discrete"][dt][key] for dt in dts]
            line = ax.semilogx(dts, values, "o-", label=f"{channel}, discrete")[0]
            ax.axhline(
                study["continuous"][key],
                color=line.get_color(),
                linestyle=":",
                label=f"{channel}, continuous",
            )
        ax.set_xlabel("sample time dt [s]")
        ax.set_ylabel(label)
        ax.grid(True, which="both", linewidth=0.3, alpha=0.6)
        ax.legend(fontsize="small")
    if title:
        fig.suptitle(title)
    return fig


def _grid(n: int, cols: int, cell: tuple[float, float]) -> tuple[Figure, list[Axes]]:
    """A new figure of ``n`` axes on ``cols`` columns, each ``cell`` inches; the rest hidden."""
    rows = max(-(-n // cols), 1)
    fig = Figure(figsize=(cell[0] * cols, cell[1] * rows), layout="constrained")
    axes = list(fig.subplots(rows, cols, squeeze=False).flat)
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


def plot_stability_grid(data: Sequence[StabilityMap], cols: int = 3, title: str = "") -> Figure:
    """Several stability maps on a grid of ``cols`` columns (see :func:`plot_stability_map`).

    Parameters
    ----------
    data : sequence of StabilityMap
        The maps, row by row.
    cols : int
        Columns of the grid; the unused cells of the last row are hidden.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure, one visible axes (with its colour bar) per map.

    Examples
    --------
    >>> from toolbox.stability import pid_map
    >>> maps = [pid_map("linear", "kp_lin", y, n=5) for y in ("ki_lin", "kd_lin")]
    >>> fig = plot_stability_grid(maps, cols=3)
    >>> [ax.get_xlabel() for ax in fig.axes if ax.get_visible() and ax.get_title()]
    ['Kp_lin [1/s]', 'Kp_lin [1/s]']
    """
    fig, axes = _grid(len(data), cols, (5.2, 4.2))
    for ax, m in zip(axes, data, strict=True):
        plot_stability_map(m, ax=ax)
    if title:
        fig.suptitle(title)
    return fig


def plot_slices(data: Sequence[Slice], cols: int = 3, title: str = "") -> Figure:
    """Several slices through the defaults on a grid of ``cols`` columns (see :func:`plot_slice`).

    Parameters
    ----------
    data : sequence of Slice
        From :func:`toolbox.stability.pid_slices`, row by row.
    cols : int
        Columns of the grid; the unused cells of the last row are hidden.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure, one visible axes per slice, the slowest mode Re λ [1/s] against the gain.

    Examples
    --------
    >>> from toolbox.stability import pid_slices
    >>> fig = plot_slices(pid_slices("angular", n=5))
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['slowest mode Re λ [1/s]', 'slowest mode Re λ [1/s]', 'slowest mode Re λ [1/s]']
    """
    fig, axes = _grid(len(data), cols, (14.0 / 3.0, 3.5))
    for ax, s in zip(axes, data, strict=True):
        plot_slice(s, ax=ax)
    if title:
        fig.suptitle(title)
    return fig


def plot_validation_grid(
    data: Sequence[tuple[Validation, StabilityMap | None, str | None, str | None]],
    cols: int = 3,
    title: str = "",
) -> Figure:
    """Several validations over their linear maps on a grid (see :func:`plot_validation`).

    Parameters
    ----------
    data : sequence of (Validation, StabilityMap or None, str or None, str or None)
        Per panel, row by row: the validation, the map drawn underneath and the gains on the
        x and y axes (None: the first two of the box).
    cols : int
        Columns of the grid; the unused cells of the last row are hidden.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure, one visible axes per panel.

    Examples
    --------
    >>> from toolbox.stability import validate
    >>> v = validate("sm", n_spread=4, n_boundary=4, t_max=20.0)
    >>> fig = plot_validation_grid([(v, None, "tol", "tol")], cols=2)
    >>> [ax.get_visible() for ax in fig.axes], fig.axes[0].get_ylabel()
    ([True, False], 'run index [-]')
    """
    fig, axes = _grid(len(data), cols, (17.0 / 3.0, 4.75))
    for ax, (validation, background, x, y) in zip(axes, data, strict=True):
        plot_validation(validation, background, ax=ax, x=x, y=y)
    if title:
        fig.suptitle(title)
    return fig
