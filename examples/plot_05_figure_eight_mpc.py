"""
The figure-eight with MPC
=========================

SPEC §6's lemniscate of Gerono, ``x = a sin t``, ``y = b sin t cos t``, tracked by the linear
time-varying MPC (OSQP; the RK4 step linearised along the previous plan, a 0.4 s horizon)
and by pure pursuit, for one lap. The reference speed falls with the curvature (19),
``v_ref = v_nom / (1 + c_κ κ)``, and the curvature peaks near the lobe tips, not at the
crossover, which is an inflection point.
"""

import math

import matplotlib.pyplot as plt
import numpy as np

from toolbox import MPCController, PurePursuit, Scenario, figure_eight, nearest_on_curve, simulate

a, b = 2.0, 1.0
points, t = figure_eight(a, b, n=200)  # waypoints (200, 2) [m] and their parameter t
path = np.concatenate([points, points[:1]])  # close the lap
world = Scenario(
    name="figure_eight",
    start=np.array([0.0, 0.0, math.atan2(b, a)]),  # on the curve, along its tangent
    path=path,
    t_max=60.0,
    lookahead=0.4,
)

runs = {
    "mpc": simulate(world, MPCController(path=path)),
    "pure pursuit": simulate(world, PurePursuit()),
}

# %%
# Cross-track error: the distance from each logged position to the continuous curve.
fig, (ax_xy, ax_e) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
ax_xy.plot(points[:, 0], points[:, 1], color="0.7", linewidth=4, label="reference")
for name, r in runs.items():
    end = int(r.end_tick[0])
    xy = r.states[: end + 1, 0, :2]
    error, _ = nearest_on_curve(xy, a, b)
    ax_xy.plot(xy[:, 0], xy[:, 1], label=name)
    ax_e.plot(r.t[: end + 1], 1000 * error, label=name)
    rms = math.sqrt(float(np.mean(error**2)))
    print(f"{name:13s} {r.outcome[0]} after {r.end_time[0]:.1f} s, RMS error {1000 * rms:.1f} mm")
ax_xy.set_aspect("equal")
ax_xy.set_xlabel("x [m]")
ax_xy.set_ylabel("y [m]")
ax_xy.legend()
ax_e.set_xlabel("t [s]")
ax_e.set_ylabel("cross-track error [mm]")
ax_e.set_yscale("log")
plt.show()

# %%
# The MPC holds the speed profile, so its lap is the slower one and its error is a fraction of
# a millimetre; pure pursuit drives at ``Kp d`` towards its look-ahead point, faster than the
# profile, and strays by centimetres where the curve bends. ``reports/figure_eight/`` runs
# every controller over two laps, with obstacles on the path too.
