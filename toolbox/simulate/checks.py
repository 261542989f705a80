"""The boundary of :func:`~toolbox.simulate.simulate`: its arguments checked before a tick runs."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from toolbox.params import FaultParams, LidarParams, RobotParams, SimParams
from toolbox.simulate.result import _light_rows
from toolbox.world import Scenario

#: RK4's stability limit on the negative real axis, |λ dt| < 2.785 (the real root of
#: 1 + z + z²/2 + z³/6 + z⁴/24 = ±1 nearest 0 is z ≈ -2.7853).
RK4_LIMIT = 2.785


def _broadcast(items: Any, n: int, who: str) -> list[Any]:
    if isinstance(items, Sequence) and not isinstance(items, str):
        if len(items) not in (1, n):
            raise ValueError(f"{who} must be one or {n} items to match the batch, got {len(items)}")
        return list(items) * (n if len(items) == 1 else 1)
    return [items] * n


def _batch_size(scenario: Any, controller: Any, robot: Any, n: int | None) -> int:
    sizes = {
        "scenario": len(scenario) if isinstance(scenario, Sequence) else None,
        "controller": getattr(controller, "batch_size", None),
        "robot": len(robot) if isinstance(robot, Sequence) else None,
    }
    if n is not None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        sizes["n"] = int(n)
    known = {k: v for k, v in sizes.items() if v is not None and v != 1}
    if len(set(known.values())) > 1:
        raise ValueError(f"batch sizes disagree: {', '.join(f'{k}={v}' for k, v in known.items())}")
    return next(iter(known.values()), 1)


#: Largest start heading accepted [rad]: beyond it float64 cannot resolve one tick's turn
#: (at 1e4 rad its spacing is 2e-12 rad); a heading is an angle, so wrap it first.
MAX_HEADING = 1e4


def _check_types(
    scenario: Any,
    controller: Any,
    avoidance: Any,
    robot: Any,
    sim: Any,
    lidar: Any,
    faults: Any,
) -> None:
    """The boundary's type checks: each argument is what the loop will call or read."""
    for value, want, name in (
        (sim, SimParams, "sim"),
        (lidar, LidarParams, "lidar"),
        (faults, FaultParams, "faults"),
    ):
        if not isinstance(value, want):
            raise TypeError(
                f"simulate: {name} must be a {want.__name__}, got {type(value).__name__}"
            )
    if not (hasattr(controller, "step") and hasattr(controller, "dt")):
        raise TypeError(
            "simulate: controller must be a controller from toolbox.controllers "
            f"(make_controller(name)), got {type(controller).__name__} {controller!r:.60}"
        )
    if not (hasattr(avoidance, "step") and hasattr(avoidance, "init")):
        raise TypeError(
            "simulate: avoidance must be a filter from toolbox.avoidance (make_filter(name)) "
            f"or None, got {type(avoidance).__name__} {avoidance!r:.60}"
        )
    items = [scenario] if isinstance(scenario, Scenario) else scenario
    if isinstance(scenario, (str, bytes)) or not isinstance(items, Sequence):
        raise TypeError(
            "simulate: scenario must be a Scenario (load_scenario(name)) or a sequence of them, "
            f"got {type(scenario).__name__}"
        )
    if len(items) == 0:
        raise ValueError("simulate: scenario must hold at least one Scenario, got an empty list")
    bad = next((s for s in items if not isinstance(s, Scenario)), None)
    if bad is not None:
        raise TypeError(f"simulate: every scenario must be a Scenario, got {type(bad).__name__}")
    robots = [robot] if isinstance(robot, RobotParams) else robot
    if not isinstance(robots, Sequence) or not all(isinstance(r, RobotParams) for r in robots):
        raise TypeError("simulate: robot must be a RobotParams or a sequence of them")


def _check_filter_matches(avoidance: Any, robots: list[RobotParams], dt: float) -> None:
    """A filter written for a tick or a robot must be run at that tick, on that robot."""
    f_dt = getattr(avoidance, "dt", None)
    if isinstance(f_dt, float) and abs(f_dt - dt) > 1e-12:
        raise ValueError(
            f"filter {avoidance.name!r} is discretised for dt={f_dt!r}, the simulation runs "
            f"at dt={dt!r}"
        )
    own = getattr(getattr(avoidance, "params", None), "robot", None)
    if isinstance(own, RobotParams):
        other = next((r for r in robots if r != own), None)
        if other is not None:
            raise ValueError(
                f"filter {avoidance.name!r} is written for {own!r}, the simulated robot is "
                f"{other!r}; pass the same RobotParams to both"
            )


def _check_controller_matches(controller: Any, robots: list[RobotParams]) -> None:
    """A controller written for a robot (the MPC predicts with its parameters) runs on it."""
    own = getattr(controller, "robot", None)
    if isinstance(own, RobotParams):
        other = next((r for r in robots if r != own), None)
        if other is not None:
            raise ValueError(
                f"controller {controller.name!r} is written for {own!r}, the simulated robot "
                f"is {other!r}; pass the same RobotParams to both (make_controller(..., "
                "robot=...))"
            )


def _check_step_size(dt: float, robots: list[RobotParams]) -> None:
    """Refuse a tick beyond RK4's stability limit for the fastest actuator pole."""
    for r in {id(r): r for r in robots}.values():
        pole = r.k_act + max(r.beta_lin, r.beta_ang)  # the velocity states' pole [1/s]
        if pole * dt >= RK4_LIMIT:
            raise ValueError(
                f"SimParams.dt = {dt!r} s is beyond RK4's stability limit for this robot: the "
                f"actuator pole k_act + beta = {pole:g} 1/s needs dt < {RK4_LIMIT / pole:.4g} s "
                f"({RK4_LIMIT} / pole)"
            )


def _check_bounds(scenarios: list[Scenario], bound: float) -> None:
    """Refuse starts and goals beyond the position bound, and headings beyond MAX_HEADING."""
    for sc in {id(sc): sc for sc in scenarios}.values():
        points = [("start", sc.start[:2]), ("goal", sc.final_point)]
        for what, point in points:
            if np.any(np.abs(point) > bound):
                raise ValueError(
                    f"scenario {sc.name!r}: the {what} ({point[0]:g}, {point[1]:g}) lies beyond "
                    f"SimParams.position_bound = {bound:g} m"
                )
        if abs(sc.start[2]) > MAX_HEADING:
            raise ValueError(
                f"scenario {sc.name!r}: the start heading {sc.start[2]:g} rad must be within "
                f"±{MAX_HEADING:g} rad (wrap it to [-π, π))"
            )


def _check_memory(ticks: int, size: int, sim: SimParams, scans: bool, n_rays: int) -> None:
    """Refuse logs that cannot fit in this machine's memory, before allocating them."""
    rows = _light_rows(ticks, sim.log_every)
    per_row = 5 + 2 * 4 + 1  # state, target and three commands, the waypoint index
    n_bytes = 8.0 * rows * size * per_row
    if scans and sim.record_scans:
        n_bytes += 8.0 * (ticks / 5 + 1) * size * n_rays
    from toolbox.budget import available_memory

    ram = available_memory()  # within a container's limit
    if ram is None:  # it cannot be told here: no check
        return
    if n_bytes > ram:
        raise ValueError(
            f"simulate: the logs of {size} robot(s) over {ticks:,} ticks would need "
            f"{n_bytes / 2**30:,.3g} GiB, more than the {ram / 2**30:.3g} GiB this process can "
            "still take; shorten t_max, or keep light logs (SimParams(log_every=0), "
            "record_scans=False)"
        )
