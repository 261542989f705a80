"""Reactive obstacle-avoidance filters of SPEC §4 and their registry by name."""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from typing import Any

from toolbox.avoidance.base import (
    Filter,
    PassThrough,
    PassThroughMemory,
    ScanFilter,
    Tick,
    check_filter_inputs,
    emergency_stop,
    stale_stop,
    unreadable_noise,
)
from toolbox.avoidance.dwa import DWA, DWAMemory, sector_ranges
from toolbox.avoidance.dwa_classic import DWAClassic, DWAClassicMemory, DWAPlan
from toolbox.avoidance.potential_field import PotentialField, PotentialFieldMemory
from toolbox.avoidance.safety_filter import STATUSES, SafetyFilter, SafetyFilterMemory
from toolbox.avoidance.vfh import VFH, Gaps, VFHMemory, find_gap, polar_histogram
from toolbox.params import RobotParams

__all__ = [
    "DWA",
    "FILTERS",
    "STATUSES",
    "VFH",
    "DWAClassic",
    "DWAClassicMemory",
    "DWAMemory",
    "DWAPlan",
    "Filter",
    "Gaps",
    "PassThrough",
    "PassThroughMemory",
    "PotentialField",
    "PotentialFieldMemory",
    "SafetyFilter",
    "SafetyFilterMemory",
    "ScanFilter",
    "Tick",
    "VFHMemory",
    "check_filter_inputs",
    "emergency_stop",
    "find_gap",
    "make_filter",
    "polar_histogram",
    "sector_ranges",
    "stale_stop",
    "unreadable_noise",
]


#: Registry: name -> filter factory taking its optional parameter set. A new filter (the
#: OSQP safety filter) registers here and every comparison, CLI choice and registry-wide test
#: picks it up.
FILTERS: dict[str, Callable[..., Any]] = {
    "none": PassThrough,
    "pf": PotentialField,
    "dwa": DWA,
    "vfh": VFH,
    "qp": SafetyFilter,
    "dwa_classic": DWAClassic,
}


def make_filter(
    name: str, params: Any = None, *, robot: RobotParams | None = None, model: Any = None
) -> Any:
    """Build an avoidance filter from the registry.

    Parameters
    ----------
    name : str
        Registry key, one of :data:`FILTERS` (``none``, ``pf``, ``dwa``, ``vfh``, ``qp``,
        ``dwa_classic``).
    params : optional
        The filter's parameter set (:class:`~toolbox.params.PotentialFieldParams`,
        :class:`~toolbox.params.DWAParams`, :class:`~toolbox.params.VFHParams`,
        :class:`~toolbox.params.QPParams`, :class:`~toolbox.params.DWAClassicParams`); its
        SPEC defaults when omitted.
    robot : RobotParams, optional
        The robot the filter runs on: it replaces the ``robot`` field of a parameter set
        that has one (``qp``, ``dwa_classic``: their barrier and rollouts use its model
        parameters and limits); the other filters use no robot parameters. ``params``'
        own robot when omitted.
    model : Model, optional
        The dynamics (:mod:`toolbox.model`), handed to a filter whose factory takes a
        ``model`` keyword (``qp`` predicts with it; ``dwa_classic`` refuses any but SPEC's,
        which its rollouts are written for); the other filters predict nothing. SPEC's
        model when omitted.

    Returns
    -------
    Filter
        The filter.

    Raises
    ------
    ValueError
        On an unknown name, a parameter set of the wrong type, a ``robot`` that is not a
        :class:`~toolbox.params.RobotParams`, or a ``params`` whose own robot is not SPEC's
        and differs from ``robot``.

    Examples
    --------
    >>> make_filter("none").name, make_filter("vfh").params.n_bins
    ('none', 36)
    >>> make_filter("qp", robot=RobotParams(k_act=2.0)).params.robot.k_act
    2.0
    """
    if name not in FILTERS:
        raise ValueError(f"filter must be one of {', '.join(FILTERS)}, got {name!r}")
    factory = FILTERS[name]
    if robot is not None and not isinstance(robot, RobotParams):
        raise ValueError(
            f"make_filter: robot must be a RobotParams or None, got {type(robot).__name__}"
        )
    if robot is not None:
        if params is None:
            params = getattr(factory(None), "params", None)
        own = getattr(params, "robot", None)
        if isinstance(own, RobotParams) and own != robot:
            if own != RobotParams():
                raise ValueError(
                    f"make_filter: params.robot = {own!r} and robot = {robot!r} differ; pass "
                    "one robot"
                )
            params = dataclasses.replace(params, robot=robot)
    if model is not None and "model" in inspect.signature(factory).parameters:
        return factory(params, model=model)
    return factory(params)
