"""Reactive obstacle-avoidance filters of SPEC §4 and their registry by name."""

from __future__ import annotations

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


def make_filter(name: str, params: Any = None) -> Any:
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

    Returns
    -------
    Filter
        The filter.

    Raises
    ------
    ValueError
        On an unknown name or a parameter set of the wrong type.

    Examples
    --------
    >>> make_filter("none").name, make_filter("vfh").params.n_bins
    ('none', 36)
    """
    if name not in FILTERS:
        raise ValueError(f"filter must be one of {', '.join(FILTERS)}, got {name!r}")
    return FILTERS[name](params)
