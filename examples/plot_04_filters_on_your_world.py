"""
Two filters compared on your own world
======================================

A world is a :class:`~toolbox.world.Scenario`: a start pose, a goal (or a path) and circular
obstacles ``[x, y, radius]`` in metres. Here a short corridor of three posts, and two filters
under the same PID: the vector field histogram (``vfh``, SPEC (16)-(17)) and the OSQP safety
filter (``qp``), which changes the command as little as it can while keeping a barrier.
"""

import numpy as np

from toolbox import Scenario
from toolbox.compare import compare, format_table
from toolbox.plotting import plot_comparison_grid

world = Scenario(
    name="my_posts",
    start=np.array([0.0, 0.0, 0.0]),  # x [m], y [m], heading θ [rad]
    goal=np.array([4.0, 0.3]),
    obstacles=np.array([[1.5, 0.1, 0.25], [2.4, -0.6, 0.3], [2.9, 0.8, 0.3]]),
    t_max=25.0,
)

# %%
# :func:`~toolbox.compare.compare` runs every (controller, filter) pair on the same worlds,
# one batch per pair, and keeps the metrics of each run.
table = compare(world, controllers=["pid"], filters=["vfh", "qp"])
print(format_table(table))

# %%
# Rows are controllers, columns filters; each panel shows the path, the obstacles with the
# robot's radius and the outcome.
fig = plot_comparison_grid(table, world="my_posts", title="PID under vfh and qp")

# %%
# On this world the histogram's gap leads ``vfh`` into a post, while ``qp`` reaches the goal
# with about 1.6 cm to spare (the ``clearance`` column: the closest the robot's disc came to an
# obstacle). Move a post, or hand ``compare`` a list of worlds, and run it again.
