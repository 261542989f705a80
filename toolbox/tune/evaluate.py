"""Gain sets side by side on held-out worlds: rates, means and paired improvements, with intervals.

The worlds are seeded worlds the tuning did not see; every gain set runs on every world in one
batch, so the comparison is paired world by world. Intervals are 95 %: Wilson's for the goal
rate (:func:`toolbox.compare.wilson_interval`), Student's t for a mean and for the mean of the
paired differences of the objective.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.compare import clutter_worlds, wilson_interval
from toolbox.params import ControllerParams, RobotParams
from toolbox.tune.optimise import Objective, batch_costs

__all__ = ["HeldOut", "held_out", "mean_interval"]


def mean_interval(values: ArrayLike, level: float = 0.95) -> dict[str, float | int | None]:
    """Mean of the finite values and its Student-t confidence interval.

    Parameters
    ----------
    values : array_like
        Samples; non-finite ones are left out.
    level : float
        Confidence level, in (0, 1).

    Returns
    -------
    dict
        ``mean``, ``low``, ``high`` (None where there is no finite value; the interval is the
        mean itself for a single value) and ``n``.

    Examples
    --------
    >>> r = mean_interval([1.0, 2.0, 3.0])
    >>> r["mean"], round(r["low"], 4), round(r["high"], 4), r["n"]
    (2.0, -0.4841, 4.4841, 3)
    """
    from scipy.stats import t as student

    v = np.asarray(values, dtype=float).reshape(-1)
    v = v[np.isfinite(v)]
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    if v.size == 0:
        return {"mean": None, "low": None, "high": None, "n": 0}
    mean = float(np.mean(v))
    if v.size == 1:
        return {"mean": mean, "low": mean, "high": mean, "n": 1}
    half = float(student.ppf(0.5 + level / 2, v.size - 1) * np.std(v, ddof=1) / math.sqrt(v.size))
    return {"mean": mean, "low": mean - half, "high": mean + half, "n": int(v.size)}


@dataclass(frozen=True)
class HeldOut:
    """Gain sets run on the same held-out worlds.

    Attributes
    ----------
    controller, filter, objective : str
        What ran and what it was scored on.
    seeds : tuple of int
        The worlds' seeds.
    runs : dict of str to dict of str to ndarray
        Per gain set (by label), :func:`toolbox.tune.run_costs` per world, shape (W,).
    """

    controller: str
    filter: str
    objective: str
    seeds: tuple[int, ...]
    runs: dict[str, dict[str, NDArray[Any]]]

    def summary(self, label: str) -> dict[str, Any]:
        """A gain set's goal rate, time, clearance, cross-track and cost, with intervals.

        Parameters
        ----------
        label : str
            The gain set.

        Returns
        -------
        dict
            ``goal_rate`` and ``goal_rate_ci95`` (Wilson), ``collision_rate``; and
            :func:`mean_interval` of ``time_to_goal_s`` (runs that reached the goal),
            ``min_clearance_m``, ``cross_track_rms_m`` and ``cost`` (all runs).
        """
        r = self.runs[label]
        n = int(r["outcome"].size)
        goals = int(np.sum(r["outcome"] == "goal"))
        lo, hi = wilson_interval(goals, n)
        return {
            "n": n,
            "goal_rate": goals / n,
            "goal_rate_ci95": [lo, hi],
            "collision_rate": float(np.mean(r["outcome"] == "collision")),
            "time_to_goal_s": mean_interval(r["time_to_goal_s"]),
            "min_clearance_m": mean_interval(r["min_clearance_m"]),
            "cross_track_rms_m": mean_interval(r["cross_track_rms_m"]),
            "cost": mean_interval(r["cost"]),
        }

    def improvement(self, baseline: str, candidate: str) -> dict[str, float | int | None]:
        """How much lower the candidate's objective is than the baseline's, paired by world.

        Parameters
        ----------
        baseline, candidate : str
            Labels of two gain sets.

        Returns
        -------
        dict
            :func:`mean_interval` of ``cost(baseline) - cost(candidate)`` over the worlds:
            positive is an improvement; an interval whose ``low`` is above 0 excludes none.
        """
        return mean_interval(self.runs[baseline]["cost"] - self.runs[candidate]["cost"])


def held_out(
    gains: Mapping[str, ControllerParams],
    controller: str,
    *,
    seeds: Sequence[int],
    filter: str = "none",
    objective: Objective = "time",
    scenario: str = "clutter",
    robot: RobotParams | None = None,
) -> HeldOut:
    """Run labelled gain sets on the same seeded worlds, all in one batch.

    Parameters
    ----------
    gains : mapping of str to ControllerParams
        Gain sets of ``controller`` by label (``{"spec": PIDParams(), "tuned": ...}``).
    controller : str
        Registry name.
    seeds : sequence of int
        The worlds' seeds (distinct from the tuning seeds for a held-out test).
    filter : str
        Registry name of the avoidance filter.
    objective : {"time", "tracking", "effort"}
        :data:`toolbox.tune.OBJECTIVES`.
    scenario : str
        Shipped scenario or TOML file.
    robot : RobotParams, optional
        The robot; SPEC defaults when omitted.

    Returns
    -------
    HeldOut
        Per label, each world's cost and metrics.
    """
    if not gains:
        raise ValueError("held_out: gains must hold at least one gain set")
    labels = list(gains)
    worlds = clutter_worlds(list(seeds), scenario)
    costs = batch_costs(
        [gains[k] for k in labels], controller, worlds, objective, filter=filter, robot=robot
    )
    runs = {k: {name: v[i] for name, v in costs.items()} for i, k in enumerate(labels)}
    return HeldOut(controller, filter, objective, tuple(int(s) for s in seeds), runs)
