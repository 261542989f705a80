"""The data a replay embeds: one run's or several runs' logs, decimated, as plain JSON values.

:func:`replay_data` turns :class:`~toolbox.simulate.RunResult` logs into the dictionary the
viewer (``viewer.js``) reads: the world (obstacles, zones, reference path, bounds, and where a
world holds them SPEC §9's polygons, walls, map and movers), the LiDAR's
ray angles, and per robot its frames (pose, speeds, commands, target), the held scans, the
controller's and the filter's logged memory (the state machine's mode, the MPC's plan and
status, VFH's histogram and gap, the safety filter's status and active rows) and its outcome
and exact final pose. Frames are kept at most ``max_rate`` per second; the held scans at the
rate the simulator took them (10 Hz at SPEC's settings), or fewer when the frames are fewer.
Wall-clock values (solve times) are left out, so the same runs give the same replay.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.params import ZoneParams
from toolbox.shapes import mover_circles, unpack_world, world_corners
from toolbox.simulate import RunResult

__all__ = [
    "FORMAT_VERSION",
    "WALL_CLOCK_FIELDS",
    "decode_ranges",
    "encode_ranges",
    "frame_stride",
    "replay_data",
]

#: Version of the embedded data's layout; the viewer checks it.
FORMAT_VERSION = 1
#: Memory fields that hold wall-clock time: not deterministic, never embedded.
WALL_CLOCK_FIELDS = frozenset({"solve_time"})
#: Digits kept after the decimal point: poses and speeds (0.1 mm), scan ranges and plans (1 mm).
_DIGITS_STATE = 4
_DIGITS_COARSE = 3
#: A plan is drawn, not read: 1 cm.
_DIGITS_PLAN = 2
#: The 16-bit code of a scan reading that is no finite range.
_NO_RANGE = 65535
#: Margin about everything drawn [m] (as the GIF animation's panels).
_MARGIN = 0.8


def _names_of(controller: str, filter_name: str) -> dict[tuple[str, str], dict[str, str]]:
    """Value-to-name tables of the enumerated memory fields, by (side, field)."""
    from toolbox.avoidance.safety_filter import STATUSES
    from toolbox.controllers.mpc import MPC_STATUSES
    from toolbox.controllers.state_machine import Mode

    out: dict[tuple[str, str], dict[str, str]] = {
        ("controller", "mode"): {str(int(m)): m.name for m in Mode},
    }
    if controller == "mpc":
        out[("controller", "status")] = {str(i): s for i, s in enumerate(MPC_STATUSES)}
    if filter_name == "qp":
        out[("filter", "status")] = {str(i): s for i, s in enumerate(STATUSES)}
    return out


def _plain(values: NDArray[Any], digits: int) -> list[Any]:
    """Rounded values as nested lists; NaN and infinities become None (JSON null)."""
    arr = np.asarray(values)
    if arr.dtype == bool or np.issubdtype(arr.dtype, np.integer):
        return arr.tolist()
    arr = arr.astype(float)
    finite = np.isfinite(arr)
    rounded = np.round(np.where(finite, arr, 0.0), digits)
    if finite.all():
        return rounded.tolist()
    obj = rounded.astype(object)
    obj[~finite] = None
    return obj.tolist()


def _exact(value: float) -> float | None:
    """A float as JSON holds it exactly (None when not finite)."""
    return float(value) if math.isfinite(value) else None


def _live_obstacles(obstacles: NDArray[np.float64]) -> NDArray[np.float64]:
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    return obs[obs[:, 2] > 0]


def _split(runs: RunResult | Sequence[RunResult]) -> list[RunResult]:
    """Every robot of ``runs`` as a batch of one, trimmed to its end."""
    items = [runs] if isinstance(runs, RunResult) else list(runs)
    if not items:
        raise ValueError("runs must hold at least one RunResult, got an empty sequence")
    robots: list[RunResult] = []
    for r in items:
        if not isinstance(r, RunResult):
            raise ValueError(f"runs must be RunResult objects, got {type(r).__name__}")
        if r.log_every != 1:
            raise ValueError(
                f"runs must have full logs (SimParams.log_every = 1), got log_every = {r.log_every}"
            )
        robots += [r.robot(i) for i in range(r.n)]
    dts = {r.dt for r in robots}
    if len(dts) > 1:
        raise ValueError(f"runs must share one tick dt, got {sorted(dts)}")
    first = _live_obstacles(robots[0].obstacles)
    for r in robots[1:]:
        other = _live_obstacles(r.obstacles)
        if other.shape != first.shape or not np.array_equal(other, first):
            raise ValueError(
                "runs must share one world (the same obstacles): a replay draws one world, "
                f"got {r.scenario_names[0]!r} beside {robots[0].scenario_names[0]!r}"
            )
    return robots


def _labels(robots: list[RunResult], labels: Sequence[str] | None) -> list[str]:
    if labels is not None:
        if isinstance(labels, str) or len(labels) != len(robots):
            raise ValueError(
                f"labels must be one string per robot ({len(robots)}), got {labels!r:.80}"
            )
        return [str(label) for label in labels]
    names = [f"{r.controller}/{r.filter}" for r in robots]
    if len(set(names)) == len(names):
        return names
    return [f"{name} #{i}" for i, name in enumerate(names)]


def _memory(
    memory: dict[str, NDArray[Any]],
    side: str,
    rows: NDArray[np.int_],
    names: dict[tuple[str, str], dict[str, str]],
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Per-frame scalar fields and the vectors the viewer draws, of one robot's memory."""
    scalars: dict[str, Any] = {}
    vectors: dict[str, Any] = {}
    for key in sorted(memory):
        if key in WALL_CLOCK_FIELDS:
            continue
        values = np.asarray(memory[key])[:, 0]  # (T, ...) of this robot
        picked = values[rows] if values.shape[0] else values[:0]
        if picked.ndim == 1:
            kind = (
                "enum"
                if (side, key) in names
                else "bool"
                if picked.dtype == bool
                else "int"
                if np.issubdtype(picked.dtype, np.integer)
                else "float"
            )
            entry: dict[str, Any] = {"kind": kind, "values": _plain(picked, _DIGITS_STATE)}
            if kind == "enum":
                entry["names"] = names[(side, key)]
            scalars[key] = entry
        elif key == "histogram" and picked.ndim == 2:
            vectors[key] = _plain(picked, _DIGITS_COARSE)
        elif key in ("plan_x", "plan_y") and picked.ndim == 2:
            vectors[key] = _plain(picked, _DIGITS_PLAN)
    return scalars, vectors


def encode_ranges(ranges: NDArray[np.float64], range_max: float) -> dict[str, Any]:
    """Scan ranges as little-endian unsigned 16-bit fixed point, base64 (``scale`` m a unit).

    About half the size of the same ranges as JSON numbers. ``65535`` stands for a reading
    that is not a finite range in ``[0, range_max]`` (a faulty sensor's NaN or negative).

    Parameters
    ----------
    ranges : ndarray, shape (S, n_rays)
        Ranges [m].
    range_max : float
        The sensor's largest range [m]; sets the unit (1 mm up to 65.534 m).

    Returns
    -------
    dict
        ``scale`` [m], ``rays`` (per scan) and ``data`` (base64 of ``S * rays`` values).

    Examples
    --------
    >>> enc = encode_ranges(np.array([[0.5, 10.0, np.nan]]), 10.0)
    >>> enc["scale"], enc["rays"], decode_ranges(enc).tolist()
    (0.001, 3, [[0.5, 10.0, nan]])
    """
    scale = 0.001
    while range_max / scale >= _NO_RANGE:
        scale *= 10.0
    arr = np.asarray(ranges, dtype=float)
    ok = np.isfinite(arr) & (arr >= 0.0) & (arr <= range_max)
    units = np.where(ok, np.rint(np.where(ok, arr, 0.0) / scale), _NO_RANGE).astype("<u2")
    return {
        "scale": scale,
        "rays": int(arr.shape[1]) if arr.ndim == 2 else 0,
        "data": base64.b64encode(units.tobytes()).decode("ascii"),
    }


def decode_ranges(encoded: dict[str, Any]) -> NDArray[np.float64]:
    """The ranges :func:`encode_ranges` encoded, shape (S, n_rays) [m]; NaN for ``65535``.

    Parameters
    ----------
    encoded : dict
        As :func:`encode_ranges` returns it.

    Returns
    -------
    ndarray, shape (S, n_rays)
        Ranges [m], to within the unit ``scale``; NaN where the reading was not a finite
        range in ``[0, range_max]``.
    """
    units = np.frombuffer(base64.b64decode(encoded["data"]), dtype="<u2")
    out = np.where(units == _NO_RANGE, np.nan, units * float(encoded["scale"]))
    return out.reshape(-1, int(encoded["rays"]))


def _robot(
    r: RunResult,
    label: str,
    ticks: NDArray[np.int_],
) -> dict[str, Any]:
    """One robot's embedded record at the frame ``ticks`` (a batch of one, trimmed).

    Its arrays stop at its first frame at or after its end: the viewer holds a robot that
    ended where it ended.
    """
    end = int(r.end_tick[0])
    ticks = ticks[: int(np.searchsorted(ticks, end, side="left")) + 1]
    k_state = np.minimum(ticks, end)
    # The command, target and memory of the tick that starts at the frame's state; a frame
    # after the end shows the last tick's.
    k_tick = np.clip(np.minimum(ticks, end - 1), 0, None)
    has_ticks = end > 0
    states = r.states[k_state, 0]
    names = _names_of(r.controller, r.filter)
    out: dict[str, Any] = {
        "label": label,
        "scenario": r.scenario_names[0],
        "controller": r.controller,
        "filter": r.filter,
        "radius": float(r.robot_radius[0]),
        "goal": [float(v) for v in r.goals[0]],
        "outcome": str(r.outcome[0]),
        "end_tick": end,
        "end_time": end * r.dt,
        "final_pose": [_exact(float(v)) for v in r.states[end, 0, :3]],
        "x": _plain(states[:, 0], _DIGITS_STATE),
        "y": _plain(states[:, 1], _DIGITS_STATE),
        "theta": _plain(states[:, 2], _DIGITS_STATE),
        "v": _plain(states[:, 3], _DIGITS_STATE),
        "omega": _plain(states[:, 4], _DIGITS_STATE),
    }
    if has_ticks:
        out["target"] = [
            _plain(r.targets[k_tick, 0, 0], _DIGITS_STATE),
            _plain(r.targets[k_tick, 0, 1], _DIGITS_STATE),
        ]
        out["command"] = [
            _plain(r.commands[k_tick, 0, 0], _DIGITS_STATE),
            _plain(r.commands[k_tick, 0, 1], _DIGITS_STATE),
        ]
        out["controller_memory"], out["controller_vectors"] = _memory(
            r.controller_memory, "controller", k_tick, names
        )
        out["filter_memory"], out["filter_vectors"] = _memory(
            r.filter_memory, "filter", k_tick, names
        )
    else:
        out["target"] = out["command"] = None
        out["controller_memory"] = out["filter_memory"] = {}
        out["controller_vectors"] = out["filter_vectors"] = {}
    if r.scans is None or not has_ticks or r.scan_ticks.size == 0:
        out["scans"] = None
        return out
    # The scan each frame's tick was handed (held since it was taken); only those embedded.
    held = np.searchsorted(r.scan_ticks, k_tick, side="right") - 1
    held = np.where(ticks < end, held, -1)  # a run that ended draws no rays
    used = np.unique(held[held >= 0])
    index = np.full(held.shape, -1)
    index[held >= 0] = np.searchsorted(used, held[held >= 0])
    # Each scan's rays start where it was taken (with a delay fault, before it was handed).
    poses = (
        r.scan_poses[used, 0] if r.scan_poses is not None else r.states[r.scan_ticks[used], 0, :3]
    )
    out["scans"] = {
        "frame_scan": index.tolist(),
        "ticks": r.scan_ticks[used].tolist(),
        "poses": _plain(poses, _DIGITS_STATE),
        "ranges": encode_ranges(r.scans[used, 0], r.range_max),
    }
    return out


def _shapes(r: RunResult, ticks: NDArray[np.int_]) -> dict[str, Any]:
    """SPEC §9's geometry of a robot's world, only what it holds (none: an empty dict).

    ``polygons`` (rings of ``[x, y]``), ``walls`` (``[ax, ay, bx, by, thickness]``), ``map``
    (``origin``, ``resolution``, ``cols``, ``rows`` and ``cells``: base64 of one byte per
    cell, 1 solid, row 0 at the bottom) and ``movers`` (``radius`` and ``x``, ``y`` per
    frame).
    """
    out: dict[str, Any] = {}
    if r.shapes is not None and r.shape_world is not None:
        polygons, walls, blocked, frame = unpack_world(r.shapes, int(r.shape_world[0]))
        if polygons:
            out["polygons"] = [_plain(p, _DIGITS_STATE) for p in polygons]
        if walls.shape[0]:
            out["walls"] = _plain(walls, _DIGITS_STATE)
        if blocked is not None:
            out["map"] = {
                "origin": [float(v) for v in frame[:3]],
                "resolution": float(frame[3]),
                "cols": int(blocked.shape[1]),
                "rows": int(blocked.shape[0]),
                "cells": base64.b64encode(blocked.astype(np.uint8).tobytes()).decode("ascii"),
            }
    if r.movers is not None and r.movers[0]:
        movers = r.movers[0]
        at = np.stack([mover_circles(movers, float(k) * r.dt) for k in ticks])  # (F, M, 3)
        out["movers"] = [
            {
                "radius": float(m.radius),
                "x": _plain(at[:, j, 0], _DIGITS_STATE),
                "y": _plain(at[:, j, 1], _DIGITS_STATE),
            }
            for j, m in enumerate(movers)
        ]
    return out


def _bounds(robots: list[RunResult], path: NDArray[np.float64] | None) -> list[float]:
    pts = [r.states[: int(r.end_tick[0]) + 1, 0, :2] for r in robots]
    pts += [r.goals for r in robots]
    if path is not None:
        pts.append(path)
    live = _live_obstacles(robots[0].obstacles)
    if live.size:
        pts += [live[:, :2] + live[:, 2:3], live[:, :2] - live[:, 2:3]]
    first = robots[0]
    if first.shapes is not None and first.shape_world is not None:
        pts.append(world_corners(first.shapes, int(first.shape_world[0])))
    allp = np.concatenate(pts)
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    if allp.size == 0:
        allp = np.zeros((1, 2))
    lo, hi = allp.min(axis=0) - _MARGIN, allp.max(axis=0) + _MARGIN
    return [float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])]


def frame_stride(dt: float, max_rate: float) -> int:
    """Ticks between frames so that frames come at most ``max_rate`` per second.

    Parameters
    ----------
    dt : float
        Tick [s].
    max_rate : float
        Frames per second at most [1/s].

    Returns
    -------
    int
        The stride, at least 1.

    Examples
    --------
    >>> frame_stride(0.02, 25.0), frame_stride(0.02, 50.0), frame_stride(0.02, 10.0)
    (2, 1, 5)
    """
    if not (isinstance(max_rate, (int, float)) and math.isfinite(max_rate) and max_rate > 0):
        raise ValueError(f"max_rate must be finite and > 0 [1/s], got {max_rate!r}")
    return max(1, math.ceil(round(1.0 / (dt * max_rate), 9)))


def replay_data(
    runs: RunResult | Sequence[RunResult],
    *,
    path: NDArray[np.float64] | None = None,
    zones: ZoneParams | None = None,
    labels: Sequence[str] | None = None,
    title: str | None = None,
    max_rate: float = 25.0,
    stride: int | None = None,
) -> dict[str, Any]:
    """The embedded data of a replay: every robot of ``runs`` in one world.

    Parameters
    ----------
    runs : RunResult or sequence of RunResult
        Full logs (``SimParams.log_every = 1``); every robot of each, in order. All must share
        ``dt`` and one world (the same obstacles). The rays need ``SimParams.record_scans``.
    path : ndarray, shape (k, 2), optional
        The reference path of path runs, drawn beneath [m].
    zones : ZoneParams, optional
        The detection, warning and critical radii drawn about each obstacle (SPEC §4 measures
        them as LiDAR range, so a robot centre inside ``radius + r_warn`` of a circle sees it
        within ``r_warn``); SPEC's when omitted.
    labels : sequence of str, optional
        One legend label per robot; ``controller/filter`` (numbered where they repeat) when
        omitted.
    title : str, optional
        Shown above the view; names the scenario, controllers and filters when omitted.
    max_rate : float
        Frames per second at most [1/s] (25: every second tick at 50 Hz).
    stride : int, optional
        Ticks between frames, overriding ``max_rate``.

    Returns
    -------
    dict
        JSON-ready: ``version``, ``title``, ``dt``, ``stride``, ``frame_ticks`` (the tick of
        each frame, the last run's end included), ``world`` (``obstacles`` as ``[x, y, r]``
        rows, ``zones``, ``path``, ``bounds`` ``[x_min, y_min, x_max, y_max]``, and only
        where the world holds them ``polygons``, ``walls``, ``map`` and ``movers`` at each
        frame, SPEC §9), ``lidar``
        (``angles``, ``range_max``) and ``robots`` (one record each, arrays per frame up to
        the robot's end: a robot's last entry holds after it ended; scan ranges encoded by
        :func:`encode_ranges`).

    Raises
    ------
    ValueError
        On no runs, light logs, runs of different ``dt`` or worlds, labels that do not match
        the robots, or a bad ``max_rate`` or ``stride``.

    Examples
    --------
    >>> from toolbox.controllers import PController
    >>> from toolbox.simulate import simulate
    >>> from toolbox.world import load_scenario
    >>> data = replay_data(simulate(load_scenario("open_field"), PController()))
    >>> data["robots"][0]["outcome"], data["stride"], data["frame_ticks"][0]
    ('goal', 2, 0)
    """
    robots = _split(runs)
    names = _labels(robots, labels)
    dt = robots[0].dt
    if stride is None:
        stride = frame_stride(dt, max_rate)
    elif isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
        raise ValueError(f"stride must be an integer >= 1 [ticks], got {stride!r}")
    zones = zones or ZoneParams()
    last = max(int(r.end_tick[0]) for r in robots)
    ticks = np.arange(0, last + 1, int(stride))
    if ticks[-1] != last:
        ticks = np.append(ticks, last)
    if path is not None:
        path = np.asarray(path, dtype=float)
        if path.ndim != 2 or path.shape[1] != 2:
            raise ValueError(f"path must have shape (k, 2), got {path.shape}")
    if title is None:
        controllers = sorted({r.controller for r in robots})
        filters = sorted({r.filter for r in robots})
        title = f"{robots[0].scenario_names[0]}: {', '.join(controllers)} / {', '.join(filters)}"
    return {
        "version": FORMAT_VERSION,
        "title": str(title),
        "dt": dt,
        "stride": int(stride),
        "frame_ticks": ticks.tolist(),
        "world": {
            "obstacles": _plain(_live_obstacles(robots[0].obstacles), _DIGITS_STATE),
            "zones": {"r_det": zones.r_det, "r_warn": zones.r_warn, "r_crit": zones.r_crit},
            "path": None if path is None else _plain(path, _DIGITS_STATE),
            "bounds": _bounds(robots, path),
            **_shapes(robots[0], ticks),
        },
        "lidar": {
            "angles": _plain(robots[0].final_scan.angles, 6),
            "range_max": float(robots[0].range_max),
        },
        "robots": [_robot(r, name, ticks) for r, name in zip(robots, names, strict=True)],
    }
