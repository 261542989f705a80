"""Figures: each ``plot_*(data, ax=None)`` returns a Figure; nothing here shows or saves.

One module per subject (runs, tracking, linear analysis, avoidance internals), re-exported here.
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
    plot_bode_channels,
    plot_dt_convergence,
    plot_loci,
    plot_locus,
    plot_nyquist,
    plot_nyquist_channels,
    plot_slice,
    plot_slices,
    plot_stability_grid,
    plot_stability_map,
    plot_validation,
    plot_validation_grid,
)
from toolbox.plotting.runs import (
    plot_obstacles,
    plot_run,
    plot_runs_grid,
    plot_shapes,
    plot_tracking_errors,
)
from toolbox.plotting.tracking import (
    plot_curvature_profile,
    plot_tracking_along,
    plot_tracking_grid,
)
from toolbox.plotting.tuning import plot_convergence, plot_tuned_point

__all__ = [
    "plot_barrier_history",
    "plot_bode",
    "plot_bode_channels",
    "plot_comparison_grid",
    "plot_convergence",
    "plot_curvature_profile",
    "plot_dt_convergence",
    "plot_dwa_fan",
    "plot_dwa_internals",
    "plot_filter_internals",
    "plot_loci",
    "plot_locus",
    "plot_nyquist",
    "plot_nyquist_channels",
    "plot_obstacles",
    "plot_outcome_rates",
    "plot_pf_internals",
    "plot_qp_plane",
    "plot_run",
    "plot_runs_grid",
    "plot_shapes",
    "plot_slice",
    "plot_slices",
    "plot_stability_grid",
    "plot_stability_map",
    "plot_tracking_along",
    "plot_tracking_errors",
    "plot_tracking_grid",
    "plot_tuned_point",
    "plot_validation",
    "plot_validation_grid",
    "plot_vfh_internals",
]
