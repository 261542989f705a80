"""
One robot's run
===============

A PID controller drives one robot past a single obstacle under the vector-field-histogram
filter (VFH, SPEC (16)-(17)). :func:`~toolbox.simulate.simulate` returns time-major logs:
``states (T+1, n, 5)``, the commands before and after the filter ``(T, n, 2)``, the
controller's and the filter's memory per tick, and each robot's outcome.
"""

import matplotlib.pyplot as plt

from toolbox import PIDController, State, load_scenario, make_filter, simulate
from toolbox.plotting import plot_run

world = load_scenario("single_obstacle")
result = simulate(world, PIDController(), make_filter("vfh"))

print(f"outcome: {result.outcome[0]} after {result.end_time[0]:.2f} s")
print("states", result.states.shape, "commands", result.commands.shape)

# %%
# The path, the obstacle and the last scan's returns. The toolbox's ``plot_*`` functions draw
# into axes you give them (``ax=``) and return the figure; they never show or save it.
fig, ax = plt.subplots(figsize=(6, 5), layout="constrained")
plot_run(result, ax=ax, title="PID under VFH on single_obstacle")
plt.show()

# %%
# Every log is an array with a leading time axis: here the speed ``v`` (state column 3) and
# the filtered command that drove it; ``result.t`` is the time of each logged state.
fig, ax = plt.subplots(figsize=(6, 3))
ax.plot(result.t, result.states[:, 0, State.V], label="v (state)")
ax.plot(result.t[:-1], result.commands_filtered[:, 0, 0], label="v_cmd after the filter")
ax.set_xlabel("t [s]")
ax.set_ylabel("v [m/s]")
ax.legend()
plt.show()
