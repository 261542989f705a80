"""
Your robot: identify its model from its logs
============================================

A robot whose actuators are slower than SPEC's, that acts 60 ms late and saturates below the
commands it is sent: its log (commands and noisy odometry) is made with the model's RK4 at a
fine step, written as a CSV file and as a ROS 2 bag (MCAP storage), and identified from each
by :func:`~toolbox.identify.identify`: ``k_act``, ``beta_lin`` and ``beta_ang`` of SPEC
(4)-(5) with 95 % intervals, the delay by a grid search, the speed limits, and the fit % on
the held-out last quarter of the log. The identified robot then replaces SPEC's in a
stability map.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from toolbox.identify import (
    identify,
    plot_identification,
    read_log,
    simulate_log,
    write_bag,
    write_csv,
)
from toolbox.params import RobotParams
from toolbox.plotting import plot_stability_map
from toolbox.stability import pid_map

# %%
# The log: one minute at 50 Hz. The commands are steps, a new level every 1.5 s, some
# beyond the robot's limits (0.6 m/s, 1.5 rad/s); the robot acts three samples (60 ms)
# late; odometry carries white noise of 5 mm and 5 mrad, the measured speeds 0.02.
true = RobotParams(k_act=2.5, beta_lin=0.4, beta_ang=0.6, v_max=0.6, omega_max=1.5)
rng = np.random.default_rng(7)
t = np.arange(0.0, 60.0, 0.02)
levels = rng.uniform([-0.4, -2.0], [0.9, 2.0], size=(t.size // 75 + 1, 2))
cmd = np.repeat(levels, 75, axis=0)[: t.size]
log = simulate_log(
    t, cmd, robot=true, delay=3, pose_sigma=0.005, speed_sigma=0.02, seed=8, name="robot"
)

folder = Path(tempfile.mkdtemp())
write_csv(log, folder / "robot.csv")
write_bag(log, folder / "robot_bag", storage="mcap")
print(sorted(p.name for p in folder.iterdir()))

# %%
# Identified from each file: the same data, the same estimates. ``limits=True`` fits the
# clamp with the rest; without it the saturated log would bias the lag.
results = {}
for name in ("robot.csv", "robot_bag"):
    results[name] = identify(read_log(folder / name), max_delay=0.12, limits=True)
    print(f"--- {name}\n{results[name].report()}")

result = results["robot_bag"]
for key in ("k_act", "beta_lin", "beta_ang", "v_max", "omega_max"):
    lo, hi = result.intervals[key]
    print(f"{key:9s} true {getattr(true, key):5.2f}  95 % [{lo:.3f}, {hi:.3f}]")

# %%
# Validation on the held-out quarter: the path and the speeds simulated from the identified
# model against the measured ones, and the fit's residuals, which should look like the
# noise: white, without structure at the command steps.
plot_identification(result)
plt.show()

# %%
# The identified robot drives the analyses: here the linear PID channel's stability map over
# ``(Kp_lin, Ki_lin)`` at ``dt = 0.02 s`` (as in the gain-sweep example) for SPEC's robot and
# for the identified one (the map is of the delay-free model; the report gives the delay
# beside it). The unstable corner of small ``Kp_lin`` and large ``Ki_lin`` is bounded by
# ``Ki < Kp (k + β + k Kd)`` in continuous time: the slower actuator (``k_act`` 2.5 against
# 5 1/s) widens it.
robot = result.robot()
fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), layout="constrained")
for ax, (label, params) in zip(
    axes, (("SPEC's robot", RobotParams()), ("identified robot", robot)), strict=True
):
    stab = pid_map("linear", "kp_lin", "ki_lin", n=61, dt=0.02, robot=params)
    plot_stability_map(stab, ax=ax)
    ax.set_title(f"{label}: k_act {params.k_act:.2f} 1/s, unstable {stab.unstable_share:.1%}")
plt.show()
