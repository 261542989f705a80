"""
Bode plot and margins of your own gains
=======================================

The loop ``L = C P`` of a channel comes from the Jacobians of the CasADi model (the plant)
and of the controller's law (``C``); nothing is typed by hand. Here the linear channel under
a PID with gains of your own, beside SPEC's defaults, continuous and as implemented.
"""

from toolbox import PIDParams, loop_tf, margins_control
from toolbox.plotting import plot_bode
from toolbox.stability import frequency_data

mine = PIDParams(kp_lin=2.0, ki_lin=0.2, kd_lin=0.05)
loops = {
    "SPEC defaults": loop_tf(PIDParams(), "linear"),
    "my gains": loop_tf(mine, "linear"),
    "my gains, dt = 0.02 s": loop_tf(mine, "linear", dt=0.02),
}

# %%
# Margins by python-control: gain margin, phase margin at the crossover, and the delay
# margin (the dead time the loop tolerates, the one that matters for a sampled loop).
for name, loop in loops.items():
    m = margins_control(loop)
    print(
        f"{name:22s} phase margin {m.phase_margin_deg:6.1f} deg at {m.crossover_rad_s:6.2f} "
        f"rad/s, delay margin {m.delay_margin_s:.3f} s"
    )

# %%
# The Bode plot: magnitude and phase of every loop, the crossovers marked.
# Like every ``plot_*`` of the toolbox, :func:`~toolbox.plotting.plot_bode` returns a
# :class:`~matplotlib.figure.Figure` and never shows it: save it (``fig.savefig("bode.png")``)
# or hand it axes of your own (``ax=``) from :func:`matplotlib.pyplot.subplots`.
data = [frequency_data(loop, name, omega_max=150.0, points=600) for name, loop in loops.items()]
fig = plot_bode(data)
