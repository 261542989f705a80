"""
A gain sweep and its stability map
==================================

The stability map of the linear PID channel over ``(Kp_lin, Ki_lin)`` as implemented at
``dt = 0.02 s``, from the Jacobians of the CasADi model and law (SPEC (9); the Schur-Cohn-Jury
test draws the boundary), beside a sweep of the nonlinear closed loop over gains of the same
plane: one robot per gain set, all in one batch.
"""

import matplotlib.pyplot as plt
import numpy as np

from toolbox import PIDController, PIDParams, load_scenario, simulate
from toolbox.plotting import plot_stability_map
from toolbox.stability import pid_map

# %%
# The map. Colour is the slowest closed-loop mode ``Re λ`` [1/s]: blue stable, red unstable,
# white at zero. The other gains stay at their SPEC defaults (``Kd_lin = 0.15``).
stab = pid_map("linear", "kp_lin", "ki_lin", n=61, dt=0.02)
print(f"unstable share of the plane: {stab.unstable_share:.2%}")

# %%
# The sweep: twelve gain sets, twelve robots in lockstep on ``open_field``.
grid = [(kp, ki) for kp in (0.1, 0.2, 0.8, 2.0) for ki in (0.0, 0.5, 1.0)]
gains = [PIDParams(kp_lin=kp, ki_lin=ki) for kp, ki in grid]
result = simulate(load_scenario("open_field"), PIDController(gains))

fig, ax = plt.subplots(figsize=(6, 4.5), layout="constrained")
plot_stability_map(stab, ax=ax)
for (kp, ki), outcome in zip(grid, result.outcome, strict=True):
    ax.plot(kp, ki, "o" if outcome == "goal" else "x", color="k", markersize=6)
ax.set_title("Linear PID as implemented; nonlinear runs: o goal, x not")
plt.show()

# %%
# Reading the map: the red corner (small ``Kp_lin``, large ``Ki_lin``) is where the linear
# loop's integrator outruns its proportional action, ``Ki < Kp (k + β + k Kd)`` in continuous
# time; sampling enlarges it a little. The nonlinear runs there still reach the goal: the
# clamp and the anti-windup bound of ±0.5 keep the unstable mode from growing before the
# robot enters the goal tolerance, so the linear verdict is the pessimistic one (the
# stability report counts where the two disagree, and why). A stable point can still fail a
# run: with ``Kp_lin = 0.1`` and no integral the approach is too slow for the 30 s limit.
for (kp, ki), outcome, t in zip(grid, result.outcome, result.end_time, strict=True):
    print(f"Kp_lin={kp:3.1f} Ki_lin={ki:3.1f}: {outcome:8s} after {t:5.2f} s")
print(f"largest Re λ on the map: {np.max(stab.measure):.3f} 1/s")
