"""Animated runs: the robot, its held scan, the obstacles, the path so far, the target.

:func:`animate_run` builds a :class:`matplotlib.animation.FuncAnimation` of a
:class:`~toolbox.simulate.RunResult` (one panel per robot, up to a 3 × 3 grid), and
:func:`save_animation` writes it as a GIF (Pillow, always there with matplotlib) or an MP4
(where ffmpeg is found). Like every figure of the toolbox it is built without pyplot.

Each frame shows, per robot: the obstacles (circles, and SPEC §9's polygons, walls and map;
its movers and the other robots of its world where they are at that tick); the avoidance
zones ``r_crit`` and ``r_warn`` as rings about the robot (SPEC §4 measures them as LiDAR
range); the rays of the scan the filter
is handed at that tick, to their returns; the reference path and the path driven so far; the
goal and the target handed to the controller (the look-ahead point of a path run); the robot
disc with its heading; and a controller's predicted plan where its memory logs one
(``plan_x``, ``plan_y``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter, writers
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from numpy.typing import NDArray

from toolbox.files import replacing
from toolbox.params import ZoneParams
from toolbox.plotting.runs import MovingCircles, plot_obstacles, plot_shapes
from toolbox.shapes import world_corners
from toolbox.simulate import RunResult

__all__ = ["MAX_PANELS", "MIN_WIDTH_PX", "animate_run", "frame_ticks", "save_animation"]

#: The narrowest animation :func:`save_animation` writes by default [px]: readable on a page.
MIN_WIDTH_PX = 640

#: At most this many robots are drawn (a 3 × 3 grid).
MAX_PANELS = 9


def frame_ticks(result: RunResult, stride: int) -> NDArray[np.int_]:
    """The logged states drawn, every ``stride`` ticks from 0, and always the last one.

    Examples
    --------
    >>> from toolbox.controllers import PController
    >>> from toolbox.simulate import simulate
    >>> from toolbox.world import load_scenario
    >>> r = simulate(load_scenario("open_field"), PController())
    >>> ticks = frame_ticks(r, 10)
    >>> int(ticks[0]), int(ticks[-1]) == r.commands.shape[0]
    (0, True)
    """
    if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
        raise ValueError(f"stride must be an integer >= 1 [ticks], got {stride!r}")
    last = result.commands.shape[0]
    ticks = np.arange(0, last + 1, int(stride))
    return ticks if ticks[-1] == last else np.append(ticks, last)


def animate_run(
    result: RunResult,
    path: NDArray[np.float64] | None = None,
    *,
    robots: list[int] | None = None,
    stride: int = 5,
    fps: float | None = None,
    zones: ZoneParams | None = None,
    panel_size: float = 3.6,
) -> FuncAnimation:
    """An animation of a run, one panel per robot.

    Parameters
    ----------
    result : RunResult
        A simulation result; the rays need ``SimParams.record_scans`` (on by default).
    path : ndarray, shape (k, 2), optional
        The reference path of a path run, drawn beneath [m].
    robots : list of int, optional
        Which robots; the first :data:`MAX_PANELS` when omitted.
    stride : int
        Ticks between frames (5: one frame per LiDAR scan at SPEC's rates).
    fps : float, optional
        Frames per second; real time (``1 / (stride dt)``) when omitted.
    zones : ZoneParams, optional
        The rings drawn about the robot; SPEC's when omitted.
    panel_size : float
        Inches per panel.

    Returns
    -------
    matplotlib.animation.FuncAnimation
        Its figure is ``.figure`` (created without pyplot); ``.frame_count`` frames.

    Raises
    ------
    ValueError
        On more than :data:`MAX_PANELS` robots, an unknown robot, or a bad stride.
    """
    chosen = list(range(min(result.n, MAX_PANELS))) if robots is None else list(robots)
    if not chosen or len(chosen) > MAX_PANELS:
        raise ValueError(f"robots must name 1 to {MAX_PANELS} robots, got {len(chosen)}")
    bad = [i for i in chosen if not 0 <= i < result.n]
    if bad:
        raise ValueError(f"robots must be in [0, {result.n}), got {bad[0]}")
    zones = zones or ZoneParams()
    ticks = frame_ticks(result, stride)
    rate = 1.0 / (stride * result.dt) if fps is None else float(fps)
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"fps must be finite and > 0, got {fps!r}")
    cols = math.ceil(math.sqrt(len(chosen)))
    rows = math.ceil(len(chosen) / cols)
    extents = [_extent(result, i, path) for i in chosen]
    aspect = max((hi[1] - lo[1]) / (hi[0] - lo[0]) for lo, hi in extents)
    height = panel_size * min(max(aspect, 0.25), 1.5) + 0.6  # the axes' labels and title
    fig = Figure(figsize=(panel_size * cols, height * rows + 0.3), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax in axes[len(chosen) :]:
        ax.set_visible(False)
    updaters: list[Callable[[int], None]] = []
    for ax, i, extent in zip(axes, chosen, extents, strict=False):
        updaters.append(_panel(ax, result, i, path, zones, extent))
    title = fig.suptitle("")

    def draw(frame: int) -> list[Any]:
        k = int(ticks[frame])
        for update in updaters:
            update(k)
        title.set_text(f"{result.controller} / {result.filter}, t = {k * result.dt:5.2f} s")
        return []

    anim = FuncAnimation(fig, draw, frames=len(ticks), interval=1000.0 / rate, blit=False)
    anim.figure = fig  # type: ignore[attr-defined]
    anim.frame_count = len(ticks)  # type: ignore[attr-defined]
    anim.fps = rate  # type: ignore[attr-defined]
    return anim


def _extent(
    result: RunResult, i: int, path: NDArray[np.float64] | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Corners of robot ``i``'s panel: its run, goal, path and obstacles, with a margin [m]."""
    obstacles = np.asarray(result.obstacles[i] if result.obstacles.ndim == 3 else result.obstacles)
    live = obstacles[obstacles[:, 2] > 0] if obstacles.size else np.zeros((0, 3))
    pts = [result.states[: int(result.end_tick[i]) + 1, i, :2], result.goals[i][None]]
    if path is not None:
        pts.append(path)
    if live.size:
        pts += [live[:, :2] + live[:, 2:3], live[:, :2] - live[:, 2:3]]
    if result.shapes is not None and result.shape_world is not None:
        pts.append(world_corners(result.shapes, int(result.shape_world[i])))
    allp = np.concatenate(pts)
    return allp.min(axis=0) - 0.8, allp.max(axis=0) + 0.8


def _panel(
    ax: Any,
    result: RunResult,
    i: int,
    path: NDArray[np.float64] | None,
    zones: ZoneParams,
    extent: tuple[NDArray[np.float64], NDArray[np.float64]],
) -> Callable[[int], None]:
    """Draw robot ``i``'s static layers on ``ax``; return the per-tick updater."""
    obstacles = result.obstacles[i] if result.obstacles.ndim == 3 else result.obstacles
    plot_obstacles(obstacles, ax)
    plot_shapes(result, i, ax)
    moving = MovingCircles(result, i, ax)
    xy = result.states[:, i, :2]
    end = int(result.end_tick[i])
    if path is not None:
        ax.plot(path[:, 0], path[:, 1], color="0.7", linewidth=1.0, linestyle="--", label="path")
    ax.plot(*result.goals[i], marker="*", markersize=11, color="C1", linestyle="none", label="goal")
    lo, hi = extent
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, linewidth=0.4, alpha=0.5)
    ax.set_title(
        f"{result.scenario_names[i]}: {result.outcome[i]} at {result.end_time[i]:.1f} s",
        fontsize="small",
    )
    radius = float(result.robot_radius[i])
    (trail,) = ax.plot([], [], color="C0", linewidth=1.4, label="driven")
    rays = LineCollection([], colors="C3", linewidths=0.5, alpha=0.45)
    ax.add_collection(rays)
    (target,) = ax.plot([], [], marker="x", color="C4", linestyle="none", label="target")
    memory = result.controller_memory
    has_plan = "plan_x" in memory and "plan_y" in memory
    (plan,) = ax.plot([], [], color="C2", linewidth=1.0, label="plan" if has_plan else None)
    body = Circle((0.0, 0.0), radius, facecolor="C0", alpha=0.35, edgecolor="C0")
    crit = Circle((0.0, 0.0), zones.r_crit, fill=False, edgecolor="C3", linestyle=":")
    warn = Circle((0.0, 0.0), zones.r_warn, fill=False, edgecolor="C1", linestyle=":")
    for patch in (body, crit, warn):
        ax.add_patch(patch)
    (heading,) = ax.plot([], [], color="k", linewidth=1.2)
    ax.legend(loc="upper right", fontsize="x-small")

    def update(k: int) -> None:
        moving.at(k)
        k_i = min(k, end)  # a finished robot stays where it ended
        x, y, theta = result.states[k_i, i, :3]
        trail.set_data(xy[: k_i + 1, 0], xy[: k_i + 1, 1])
        for patch in (body, crit, warn):
            patch.center = (x, y)
        heading.set_data(
            [x, x + 1.6 * radius * math.cos(theta)], [y, y + 1.6 * radius * math.sin(theta)]
        )
        tick = min(k_i, result.commands.shape[0] - 1)
        if result.scans is not None and tick >= 0 and k_i < end:
            scan = result.scan_at(tick, i)
            origin = scan.poses[0, :2]
            segments = np.stack([np.broadcast_to(origin, scan.points[0].shape), scan.points[0]], 1)
            rays.set_segments(list(segments))
        else:
            rays.set_segments([])
        if k_i < end:
            target.set_data([result.targets[tick, i, 0]], [result.targets[tick, i, 1]])
        else:
            target.set_data([], [])
        if has_plan and k_i < end:
            plan.set_data(memory["plan_x"][tick, i], memory["plan_y"][tick, i])
        else:
            plan.set_data([], [])

    return update


def save_animation(
    result: RunResult,
    filename: str | Path,
    path: NDArray[np.float64] | None = None,
    *,
    stride: int = 5,
    fps: float | None = None,
    dpi: float | None = None,
    robots: list[int] | None = None,
    panel_size: float = 3.6,
    progress: Callable[[int], None] | None = None,
) -> int:
    """Write an animation of a run as ``.gif`` (Pillow) or ``.mp4`` (ffmpeg).

    Parameters
    ----------
    result : RunResult
        The run.
    filename : str or Path
        Where; the suffix chooses the format.
    path : ndarray, optional
        The reference path of a path run [m].
    stride, fps, robots, panel_size
        See :func:`animate_run`.
    dpi : float, optional
        Resolution of the frames; by default enough for a frame :data:`MIN_WIDTH_PX` wide
        (and at least 72).
    progress : callable, optional
        Called with ``1`` after each frame (a :class:`toolbox.harness.Progress` fits).

    Returns
    -------
    int
        Frames written.

    Raises
    ------
    ValueError
        On a suffix other than ``.gif`` or ``.mp4``, or ``.mp4`` without ffmpeg.
    """
    target = Path(filename)
    suffix = target.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"filename must end in .gif or .mp4, got {str(target)!r}")
    if suffix == ".mp4" and not writers.is_available("ffmpeg"):
        raise ValueError("an .mp4 needs ffmpeg on the PATH; write a .gif instead")
    anim = animate_run(result, path, robots=robots, stride=stride, fps=fps, panel_size=panel_size)
    if dpi is None:
        dpi = max(72.0, MIN_WIDTH_PX / anim.figure.get_figwidth())  # type: ignore[attr-defined]
    rate = anim.fps  # type: ignore[attr-defined]
    writer = PillowWriter(fps=rate) if suffix == ".gif" else FFMpegWriter(fps=rate)
    target.parent.mkdir(parents=True, exist_ok=True)
    callback = None if progress is None else (lambda i, n: progress(1))
    # Written beside the target and renamed into place: a failed render loses nothing.
    with replacing(target) as partial:
        anim.save(str(partial), writer=writer, dpi=dpi, progress_callback=callback)
    return int(anim.frame_count)  # type: ignore[attr-defined]
