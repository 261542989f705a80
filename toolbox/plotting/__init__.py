"""Figures: each ``plot_*(data, ax=None)`` returns a Figure; nothing here shows or saves.

One module per subject (runs, linear analysis, avoidance internals), re-exported here.
"""

from toolbox.plotting.runs import plot_obstacles, plot_run, plot_runs_grid

__all__ = ["plot_obstacles", "plot_run", "plot_runs_grid"]
