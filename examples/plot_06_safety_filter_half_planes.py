"""
The safety filter's half-planes at a tick
=========================================

The ``qp`` filter solves, at every tick, a small quadratic programme in the command
``u = (v, ω)``: stay as close as it can to the controller's command ``u_nom`` while every
LiDAR return within ``r_det`` keeps its discrete-time barrier condition
``h_i(x_{k+1}(u)) ≥ (1 − γ) h_i(x_k)``. Linearised in ``u``, each condition is a half-plane
``g_i · u ≥ b_i`` of the ``(v, ω)`` plane. :func:`~toolbox.avoidance.safety_filter.qp_plane`
rebuilds the programme of one tick from the logs of a run.
"""

import matplotlib.pyplot as plt
import numpy as np

from toolbox import PIDController, SimParams, load_scenario, make_filter, simulate
from toolbox.avoidance.safety_filter import qp_plane
from toolbox.plotting import plot_barrier_history, plot_qp_plane

# The plane is rebuilt from the recorded scans: keep them.
result = simulate(
    load_scenario("slalom"), PIDController(), make_filter("qp"), sim=SimParams(record_scans=True)
)
print(f"outcome: {result.outcome[0]} after {result.end_time[0]:.2f} s")

# %%
# The tick with the most active rows (``tick=`` picks another). Shaded commands break some
# row; the red lines are the rows the solution lies on.
plane = qp_plane(result)
print(f"tick {plane.tick}: {len(plane.b)} rows, {int(np.sum(plane.active))} active")
fig, ax = plt.subplots(figsize=(6, 4.5), layout="constrained")
plot_qp_plane(plane, ax=ax)
plt.show()

# %%
# Over the whole run: the smallest barrier value and what the filter did on each tick.
fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
plot_barrier_history({"pid": result}, ax=ax)
plt.show()
