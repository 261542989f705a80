"""
A Monte-Carlo with confidence intervals
=======================================

:func:`~toolbox.compare.monte_carlo` runs every (controller, filter) pair on the same seeded
clutter worlds (``clutter`` with ``--seed N``: world ``N`` is always the same world) and
summarises each pair: outcome rates, the Wilson 95 % interval of the goal rate, and medians
with quartiles of every metric. Twelve worlds keep this example short; the comparison report
uses 200 per pair, and the interval says why: twelve runs pin a rate down to tens of percent.
"""

from toolbox.compare import monte_carlo, wilson_interval
from toolbox.plotting import plot_outcome_rates

mc = monte_carlo(range(12), controllers=["pid", "pp"], filters=["vfh", "qp"])
summary = mc.summary()  # summary[controller][filter]

for c in mc.controllers:
    for f in mc.filters:
        s = summary[c][f]
        lo, hi = s["success_ci95"]
        t = s["medians"]["time_to_goal_s"]["median"]
        median = "-" if t is None else f"{t:.1f} s"
        print(
            f"{c:3s} + {f:3s}: goal {s['rates']['goal']:.0%} (95 % CI {lo:.0%}-{hi:.0%}), "
            f"median time to goal {median}"
        )

# %%
# The interval is Wilson's score interval, which stays inside [0, 1] and is honest at rates
# near 0 or 1, where the normal approximation is not: 12 goals in 12 runs still leaves
# the true rate anywhere above about 76 %.
lo, hi = wilson_interval(12, 12)
print(f"12 of 12: [{lo:.3f}, {hi:.3f}]")

# %%
# Outcome rates of every pair, with their intervals:
fig = plot_outcome_rates(summary, title="12 seeded clutter worlds per pair")
