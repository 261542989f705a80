"""Figures of the avoidance comparison: trajectory grids, outcome rates, filter internals.

Each ``plot_*`` returns a matplotlib Figure; nothing here shows or saves.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from toolbox.compare import RESULT_OUTCOMES, Comparison
from toolbox.geometry import tracking_errors
from toolbox.params import VFHParams, ZoneParams
from toolbox.plotting.base import figure_axes
from toolbox.plotting.runs import plot_obstacles, plot_run
from toolbox.simulate import RunResult

__all__ = [
    "OUTCOME_COLOURS",
    "plot_barrier_history",
    "plot_comparison_grid",
    "plot_dwa_fan",
    "plot_dwa_internals",
    "plot_filter_internals",
    "plot_outcome_rates",
    "plot_pf_internals",
    "plot_qp_plane",
    "plot_vfh_internals",
]

#: One colour per outcome, the same in every figure.
OUTCOME_COLOURS = {
    "goal": "C2",
    "collision": "C3",
    "stalled": "C1",
    "timeout": "0.5",
    "diverged": "C4",
}
_ZONE_STYLE: dict[str, tuple[str, Any]] = {
    "r_crit": ("C3", ":"),
    "r_warn": ("C1", "--"),
    "r_det": ("C0", "-."),
}


def _draw_zones(ax: Axes, centre: tuple[float, float], zones: ZoneParams) -> None:
    for name, (colour, style) in _ZONE_STYLE.items():
        radius = getattr(zones, name)
        ax.add_patch(
            Circle(centre, radius, fill=False, edgecolor=colour, linestyle=style, linewidth=0.8)
        )


def plot_comparison_grid(
    comparison: Comparison,
    world: int | str = 0,
    zones: ZoneParams | None = None,
    title: str | None = None,
) -> Figure:
    """Trajectories of every combination in one world: controllers as rows, filters as columns.

    Each panel shows the obstacles, the path, the start (dot), the goal (star), the robot disc
    at the end and, around it, the avoidance zones ``r_crit``, ``r_warn`` and ``r_det``
    measured from the sensor (the robot's centre).

    Parameters
    ----------
    comparison : Comparison
        From :func:`toolbox.compare.compare` with ``keep_results``.
    world : int or str
        Index or name of the world.
    zones : ZoneParams, optional
        Zones to draw; SPEC defaults when omitted.
    title : str, optional
        Figure title; the world's name when omitted.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure.
    """
    if not comparison.results:
        raise ValueError("plot_comparison_grid needs a comparison run with keep_results=True")
    zones = zones or ZoneParams()
    i = comparison.scenarios.index(world) if isinstance(world, str) else int(world)
    rows, cols = comparison.controllers, comparison.filters
    runs = {(c, f): comparison.results[(c, f)].robot(i) for c in rows for f in cols}
    # One extent for every panel: all paths, goals and obstacles, with a margin.
    obs = next(iter(runs.values())).obstacles.reshape(-1, 3)
    obs = obs[obs[:, 2] > 0]
    xy = np.concatenate([one.states[:, 0, :2] for one in runs.values()] + [obs[:, :2]])
    lo = np.minimum(xy.min(axis=0), (obs[:, :2] - obs[:, 2:]).min(axis=0, initial=np.inf))
    hi = np.maximum(xy.max(axis=0), (obs[:, :2] + obs[:, 2:]).max(axis=0, initial=-np.inf))
    lo, hi = lo - 0.5, hi + 0.5
    panel_w = 3.1
    panel_h = float(np.clip(panel_w * (hi[1] - lo[1]) / (hi[0] - lo[0]), 1.2, 4.0)) + 0.5
    fig = Figure(figsize=(panel_w * len(cols), panel_h * len(rows) + 0.8), layout="constrained")
    axes = fig.subplots(len(rows), len(cols), squeeze=False, sharex=True, sharey=True)
    for r, c in enumerate(rows):
        for j, f in enumerate(cols):
            ax = axes[r, j]
            one = runs[(c, f)]
            outcome, t_end = str(one.outcome[0]), float(one.end_time[0])
            plot_run(one, ax=ax, scan=False, title=f"{c} / {f}: {outcome} at {t_end:.1f} s")
            legend = ax.get_legend()
            if legend is not None:
                legend.remove()
            ax.title.set_fontsize("small")
            ax.title.set_color(OUTCOME_COLOURS.get(outcome, "k"))
            end = one.states[-1, 0, :2]
            _draw_zones(ax, (float(end[0]), float(end[1])), zones)
            if r < len(rows) - 1:
                ax.set_xlabel("")
            if j:
                ax.set_ylabel("")
    axes[0, 0].set_xlim(lo[0], hi[0])
    axes[0, 0].set_ylim(lo[1], hi[1])
    handles = [
        Line2D([], [], color="C0", label="path"),
        Line2D([], [], color="C2", marker="o", linestyle="none", label="start"),
        Line2D([], [], color="C1", marker="*", markersize=10, linestyle="none", label="goal"),
    ] + [
        Line2D([], [], color=colour, linestyle=style, label=f"{name} = {getattr(zones, name):g} m")
        for name, (colour, style) in _ZONE_STYLE.items()
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize="small")
    fig.suptitle(title or comparison.scenarios[i])
    return fig


def plot_outcome_rates(
    summary: Mapping[str, Mapping[str, Mapping[str, Any]]], title: str = ""
) -> Figure:
    """Stacked bars of the outcome rates of every combination, one panel per controller.

    Parameters
    ----------
    summary : mapping
        ``summary[controller][filter]`` as :meth:`toolbox.compare.Comparison.summary` gives.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure.
    """
    ctrls = list(summary)
    fig = Figure(figsize=(2.2 + 2.0 * len(ctrls), 3.6), layout="constrained")
    axes = fig.subplots(1, len(ctrls), squeeze=False, sharey=True)[0]
    for ax, c in zip(axes, ctrls, strict=True):
        filts = list(summary[c])
        x = np.arange(len(filts))
        bottom = np.zeros(len(filts))
        for outcome in RESULT_OUTCOMES:
            share = np.array([100.0 * summary[c][f]["rates"][outcome] for f in filts])
            ax.bar(x, share, bottom=bottom, color=OUTCOME_COLOURS[outcome], width=0.7)
            bottom += share
        for k, f in enumerate(filts):
            ax.text(k, 101, f"{100 * summary[c][f]['rates']['goal']:.0f}", ha="center", fontsize=8)
        ax.set_xticks(x, filts)
        ax.set_title(f"controller {c}", fontsize="medium")
        ax.set_xlabel("filter")
        ax.set_ylim(0, 108)
        ax.grid(True, axis="y", linewidth=0.4, alpha=0.6)
    axes[0].set_ylabel("share of worlds [%]")
    fig.legend(
        handles=[Patch(color=OUTCOME_COLOURS[o], label=o) for o in RESULT_OUTCOMES],
        loc="outside lower center",
        ncols=len(RESULT_OUTCOMES),
        fontsize="small",
    )
    if title:
        fig.suptitle(title)
    return fig


def _one(result: RunResult, robot: int, keys: tuple[str, ...], who: str) -> RunResult:
    missing = [k for k in keys if k not in result.filter_memory]
    if missing:
        raise ValueError(f"{who} needs a run of that filter; memory lacks {missing[0]!r}")
    return result.robot(robot)


def plot_vfh_internals(
    result: RunResult,
    robot: int = 0,
    ax: Axes | None = None,
    params: VFHParams | None = None,
) -> Figure:
    """VFH's polar histogram over a run, with the chosen gap and the target direction.

    Parameters
    ----------
    result : RunResult
        A run with the VFH filter.
    robot : int
        Which robot of the batch.
    ax : matplotlib Axes, optional
        Where to draw; a new figure when omitted.
    params : VFHParams, optional
        Supplies ``h_free`` for the colour scale; SPEC defaults when omitted.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on: that of ``ax`` when given, else a new one.
    """
    params = params or VFHParams()
    one = _one(result, robot, ("histogram", "gap_angle", "active"), "plot_vfh_internals")
    fig, ax = figure_axes(ax, (7.0, 3.0))
    hist = one.filter_memory["histogram"][:, 0]  # (T, n_bins)
    t_end = one.t[-1] if one.t.size > 1 else one.dt
    image = ax.imshow(
        hist.T,
        origin="lower",
        aspect="auto",
        extent=(0.0, float(t_end), -180.0, 180.0),
        cmap="Greys",
        vmin=0.0,
        vmax=4.0 * params.h_free,
        interpolation="nearest",
    )
    fig.colorbar(image, ax=ax, label="density h [1/m]", extend="max")
    t = one.t[:-1]
    active = one.filter_memory["active"][:, 0]
    gap = np.degrees(one.filter_memory["gap_angle"][:, 0])
    ax.plot(t[active], gap[active], ".", color="C3", markersize=3, label="chosen gap θ_gap")
    _, beta = tracking_errors(one.states[:-1, 0], one.targets[:, 0])
    ax.plot(t, np.degrees(beta), color="C0", linewidth=1.0, label="target direction")
    ax.axhspan(
        -np.degrees(params.front_half_angle),
        np.degrees(params.front_half_angle),
        color="C2",
        alpha=0.12,
        label="front sector",
    )
    ax.set_ylim(-180, 180)
    ax.set_yticks(np.arange(-180, 181, 90))
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("body-frame angle φ [deg]")
    ax.set_title(f"VFH histogram and chosen gap ({one.scenario_names[0]}, {one.controller})")
    ax.legend(loc="upper right", fontsize="x-small")
    return fig


def plot_pf_internals(result: RunResult, robot: int = 0, ax: Axes | None = None) -> Figure:
    """The potential field's repulsive force over a run: magnitude, direction, speed factor.

    ``|F_rep|`` on a log axis, ``angle(F_rep)`` on the right axis; the background is shaded
    where the speed factor is below 1 (light) and where it is 0, so that ``v_safe = 0`` (dark).

    Parameters
    ----------
    result : RunResult
        A run with the potential-field filter.
    robot : int
        Which robot of the batch.
    ax : matplotlib Axes, optional
        Where to draw; a new figure when omitted.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on: that of ``ax`` when given, else a new one.
    """
    one = _one(result, robot, ("force", "force_angle", "speed_factor"), "plot_pf_internals")
    fig, ax = figure_axes(ax, (7.0, 3.0))
    t = one.t[:-1]
    mem = one.filter_memory
    magnitude = np.hypot(mem["force"][:, 0, 0], mem["force"][:, 0, 1])
    factor = mem["speed_factor"][:, 0]
    ax.fill_between(
        t,
        0,
        1,
        where=factor < 1,
        color="C1",
        alpha=0.15,
        step="post",
        transform=ax.get_xaxis_transform(),
        label="speed factor < 1",
    )
    ax.fill_between(
        t,
        0,
        1,
        where=factor <= 0,
        color="C1",
        alpha=0.45,
        step="post",
        transform=ax.get_xaxis_transform(),
        label="speed factor 0 (v = 0)",
    )
    ax.semilogy(t, np.maximum(magnitude, 1e-3), color="C3", label="|F_rep| (floor 1e-3)")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("|F_rep| [1/m²]")
    right = ax.twinx()
    right.plot(
        t, np.degrees(mem["force_angle"][:, 0]), color="C0", linewidth=0.9, label="angle(F_rep)"
    )
    right.set_ylim(-190, 190)
    right.set_yticks(np.arange(-180, 181, 90))
    right.set_ylabel("angle(F_rep), body frame [deg]")
    handles = [*ax.get_legend_handles_labels()[0], *right.get_legend_handles_labels()[0]]
    ax.legend(handles=handles, loc="upper right", fontsize="x-small")
    ax.set_title(f"Potential field: repulsive force ({one.scenario_names[0]}, {one.controller})")
    ax.grid(True, linewidth=0.4, alpha=0.6)
    return fig


def plot_dwa_internals(
    result: RunResult,
    robot: int = 0,
    ax: Axes | None = None,
    zones: ZoneParams | None = None,
) -> Figure:
    """DWA's sector ranges over a run and the side its turn term chose.

    Parameters
    ----------
    result : RunResult
        A run with the DWA filter.
    robot : int
        Which robot of the batch.
    ax : matplotlib Axes, optional
        Where to draw; a new figure when omitted.
    zones : ZoneParams, optional
        Zone radii drawn as horizontal lines; SPEC defaults when omitted.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on: that of ``ax`` when given, else a new one.
    """
    zones = zones or ZoneParams()
    one = _one(result, robot, ("r_front", "r_left", "r_right", "side"), "plot_dwa_internals")
    fig, ax = figure_axes(ax, (7.0, 3.0))
    t = one.t[:-1]
    mem = one.filter_memory
    top = 1.25 * zones.r_det  # an empty sector (inf) is drawn at the top of the axes
    for key, colour in (("r_front", "k"), ("r_left", "C0"), ("r_right", "C3")):
        ax.plot(t, np.minimum(mem[key][:, 0], top), color=colour, linewidth=1.0, label=key)
    for name, (colour, style) in _ZONE_STYLE.items():
        ax.axhline(getattr(zones, name), color=colour, linestyle=style, linewidth=0.7)
    side = mem["side"][:, 0]
    ax.fill_between(
        t, 0, top, where=side > 0, color="C0", alpha=0.12, step="post", label="turning left"
    )
    ax.fill_between(
        t, 0, top, where=side < 0, color="C3", alpha=0.12, step="post", label="turning right"
    )
    ax.set_ylim(0, top)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("sector minimum range [m]")
    ax.set_title(f"DWA: sector ranges and chosen side ({one.scenario_names[0]}, {one.controller})")
    ax.legend(loc="upper right", fontsize="x-small", ncols=2)
    ax.grid(True, linewidth=0.4, alpha=0.6)
    return fig


def plot_filter_internals(runs: Mapping[str, tuple[RunResult, int]], title: str = "") -> Figure:
    """One figure of the filters' internals over a run each: VFH, potential field, DWA.

    Parameters
    ----------
    runs : mapping
        ``{"vfh" | "pf" | "dwa": (result, robot)}``; any subset, drawn in that order.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        A new figure.
    """
    drawers = {"vfh": plot_vfh_internals, "pf": plot_pf_internals, "dwa": plot_dwa_internals}
    unknown = [k for k in runs if k not in drawers]
    if unknown or not runs:
        raise ValueError(
            f"plot_filter_internals draws {', '.join(drawers)}; got {list(runs) or 'nothing'}"
        )
    fig = Figure(figsize=(8.0, 3.0 * len(runs)), layout="constrained")
    axes = fig.subplots(len(runs), 1, squeeze=False)[:, 0]
    for ax, (key, (result, robot)) in zip(axes, runs.items(), strict=True):
        drawers[key](result, robot, ax)
    if title:
        fig.suptitle(title)
    return fig


def plot_qp_plane(data: Any, ax: Axes | None = None) -> Figure:
    """The ``(v, ω)`` plane of one QP: the box, each row's half-plane, ``u_nom`` and ``u``.

    Parameters
    ----------
    data : QPPlane
        From :func:`toolbox.avoidance.safety_filter.qp_plane`.
    ax : Axes, optional
        Draw into these axes.

    Returns
    -------
    Figure
        The figure drawn on: that of ``ax`` when given, else a new one.
    """
    fig, ax = figure_axes(ax, (5.5, 4.5))
    vm, wm = data.box
    v = np.linspace(-vm, vm, 2)
    for g, b, act in zip(data.g, data.b, data.active, strict=True):
        colour, width = ("C3", 1.6) if act else ("0.6", 0.8)
        if abs(g[1]) > 1e-9:  # ω = (b - g_v v) / g_ω
            ax.plot(v, (b - g[0] * v) / g[1], color=colour, linewidth=width)
        else:
            ax.axvline(b / g[0], color=colour, linewidth=width)
    # Shade the commands that break some row (the infeasible side).
    vv, ww = np.meshgrid(np.linspace(-vm, vm, 201), np.linspace(-wm, wm, 201))
    bad = np.zeros(vv.shape, dtype=bool)
    for g, b in zip(data.g, data.b, strict=True):
        bad |= g[0] * vv + g[1] * ww < b
    ax.contourf(vv, ww, bad.astype(float), levels=[0.5, 1.5], colors=["C3"], alpha=0.15)
    ax.plot(*data.nominal, "o", color="C0", label="u_nom (filter input)")
    ax.plot(*data.solution, "*", color="C2", markersize=12, label=f"u ({data.status})")
    ax.plot([], [], color="C3", label="active row")
    ax.plot([], [], color="0.6", label="inactive row")
    ax.set_xlim(-vm, vm)
    ax.set_ylim(-wm, wm)
    ax.set_xlabel("v [m/s]")
    ax.set_ylabel("ω [rad/s]")
    ax.set_title(f"QP at tick {data.tick}: shaded commands break a barrier row")
    ax.legend(loc="lower left", fontsize="small")
    return fig


def plot_barrier_history(
    results: Mapping[str, RunResult], robot: int = 0, ax: Axes | None = None
) -> Figure:
    """``min_i h_i`` over runs of the ``qp`` filter, with its fallback ticks marked.

    Parameters
    ----------
    results : mapping of str to RunResult
        Label to a ``qp`` run.
    robot : int
        Robot index in each run.
    ax : Axes, optional
        Draw into these axes.

    Returns
    -------
    Figure
        The figure drawn on: that of ``ax`` when given, else a new one.
    """
    fig, ax = figure_axes(ax, (7.0, 3.5))
    for i, (label, res) in enumerate(results.items()):
        k = int(res.end_tick[robot])
        h = res.filter_memory["min_h"][:k, robot]
        t = res.t[1 : k + 1]
        ax.plot(t, np.where(np.isfinite(h), h, np.nan), color=f"C{i}", label=label)
        fallback = res.filter_memory["status"][:k, robot] >= 2
        ax.plot(t[fallback], h[fallback], "x", color=f"C{i}")
    ax.axhline(0.0, color="k", linewidth=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("min h over the returns [m]")
    ax.set_title("Barrier over a run (× marks a tick backtracked, on the slack QP or stopped)")
    ax.legend(fontsize="small")
    return fig


def plot_dwa_fan(
    plan: Any, obstacles: np.ndarray | None = None, robot: int = 0, ax: Axes | None = None
) -> Figure:
    """A fan of ``dwa_classic`` rollouts at one plan: admissible, inadmissible and the chosen.

    Parameters
    ----------
    plan : DWAPlan
        From :meth:`toolbox.avoidance.DWAClassic.plan`.
    obstacles : ndarray, shape (m, 3), optional
        Circles to draw [m].
    robot : int
        Robot index in the plan.
    ax : Axes, optional
        Draw into these axes.

    Returns
    -------
    Figure
        The figure drawn on: that of ``ax`` when given, else a new one.
    """
    fig, ax = figure_axes(ax, (6.5, 5.0))
    if obstacles is not None:
        plot_obstacles(obstacles, ax)
    traj = plan.trajectories[robot]
    ok = plan.admissible[robot]
    for j in range(traj.shape[0]):
        colour, alpha = ("C0", 0.35) if ok[j] else ("C3", 0.25)
        ax.plot(traj[j, :, 0], traj[j, :, 1], color=colour, alpha=alpha, linewidth=0.7)
    best = int(plan.best[robot])
    if best >= 0:
        ax.plot(traj[best, :, 0], traj[best, :, 1], color="C2", linewidth=2.0)
    start = traj[0, 0]
    ax.add_patch(Circle((start[0], start[1]), 0.2, fill=False, edgecolor="k"))
    ax.plot(*plan.aim[robot], "*", color="C1", markersize=12)
    ax.legend(
        handles=[
            Line2D([], [], color="C0", label=f"admissible ({int(ok.sum())})"),
            Line2D([], [], color="C3", label=f"inadmissible ({int((~ok).sum())})"),
            Line2D([], [], color="C2", linewidth=2, label="chosen"),
            Line2D([], [], color="C1", marker="*", linestyle="", label="heading aim"),
        ],
        fontsize="small",
        loc="upper left",
    )
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("dwa_classic: every sampled command rolled out through RK4")
    return fig
