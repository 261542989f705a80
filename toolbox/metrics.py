"""Per-run metrics computed from a :class:`~toolbox.simulate.RunResult`."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from toolbox.simulate import RunResult
from toolbox.world import clearance

__all__ = ["min_clearance", "path_length"]


def _alive(result: RunResult) -> NDArray[np.bool_]:
    """Mask ``(T + 1, n)``: the states up to and including each robot's last one."""
    return np.arange(result.states.shape[0])[:, None] <= result.end_tick[None, :]


def path_length(result: RunResult) -> NDArray[np.float64]:
    """Distance travelled by each robot until its run ended [m], shape (n,).

    Examples
    --------
    >>> from toolbox import PIDController, load_scenario, simulate
    >>> r = simulate(load_scenario("open_field"), PIDController())
    >>> bool(4.9 < path_length(r)[0] < 5.5)  # the straight line is 5 m
    True
    """
    steps = np.hypot(*np.diff(result.states[:, :, :2], axis=0).transpose(2, 0, 1))
    return np.asarray(np.where(_alive(result)[1:], steps, 0.0).sum(axis=0))


def min_clearance(result: RunResult) -> NDArray[np.float64]:
    """Smallest gap between the robot disc and any obstacle surface over each run [m], (n,).

    ``inf`` in a world without obstacles; negative after a collision.
    """
    ticks, n = result.states.shape[:2]
    obs = result.obstacles
    flat = result.states.reshape(ticks * n, 5)
    if obs.ndim == 3:
        obs = np.broadcast_to(obs[None], (ticks, *obs.shape)).reshape(ticks * n, *obs.shape[1:])
    gaps = clearance(flat, obs, 0.0).reshape(ticks, n) - result.robot_radius[None, :]
    return np.asarray(np.where(_alive(result), gaps, np.inf).min(axis=0))
