"""Figures: each ``plot_*(data, ax=None)`` returns a Figure; nothing here shows or saves.

One module per subject (runs, linear analysis, avoidance internals), re-exported here.
"""

from toolbox.plotting.avoidance import (
    plot_barrier_history,
    plot_comparison_grid,
    plot_dwa_fan,
    plot_dwa_internals,
    plot_filter_internals,
    plot_outcome_rates,
    plot_pf_internals,
    plot_qp_plane,
    plot_vfh_internals,
)
from toolbox.plotting.linear import (
    plot_bode,
    plot_locus,
    plot_nyquist,
    plot_slice,
    plot_stability_map,
    plot_validation,
)
from toolbox.plotting.runs import plot_obstacles, plot_run, plot_runs_grid

__all__ = [
    "plot_barrier_history",
    "plot_bode",
    "plot_comparison_grid",
    "plot_dwa_fan",
    "plot_dwa_internals",
    "plot_filter_internals",
    "plot_locus",
    "plot_nyquist",
    "plot_obstacles",
    "plot_outcome_rates",
    "plot_pf_internals",
    "plot_qp_plane",
    "plot_run",
    "plot_runs_grid",
    "plot_slice",
    "plot_stability_map",
    "plot_validation",
    "plot_vfh_internals",
]
