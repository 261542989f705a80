"""Gains by design and by optimisation, checked on worlds the tuning did not see.

* :mod:`toolbox.tune.design`: P, PI or PID gains of one channel for a crossover and a phase
  margin (or the fastest crossover that meets given margins), on the model's own plants;
* :mod:`toolbox.tune.optimise`: gains minimising a closed-loop objective over seeded worlds,
  by differential evolution, subject to the linear margins;
* :mod:`toolbox.tune.evaluate`: gain sets side by side on held-out worlds, with intervals;
* :mod:`toolbox.tune.gains`: gain files (TOML), read strictly and written.
"""

from __future__ import annotations

from toolbox.tune.design import (
    FORMS,
    ChannelDesign,
    DesignError,
    design_channel,
    design_loop,
    design_params,
    pid_tf,
)
from toolbox.tune.evaluate import HeldOut, held_out, mean_interval
from toolbox.tune.gains import MAX_GAINS_TOML_BYTES, gains_toml, parse_gains, read_gains
from toolbox.tune.optimise import (
    INFEASIBLE,
    OBJECTIVES,
    TuneResult,
    batch_costs,
    cross_track_rms,
    linear_margins,
    margin_shortfall,
    path_distance,
    run_costs,
    tune,
)

__all__ = [
    "FORMS",
    "INFEASIBLE",
    "MAX_GAINS_TOML_BYTES",
    "OBJECTIVES",
    "ChannelDesign",
    "DesignError",
    "HeldOut",
    "TuneResult",
    "batch_costs",
    "cross_track_rms",
    "design_channel",
    "design_loop",
    "design_params",
    "gains_toml",
    "held_out",
    "linear_margins",
    "margin_shortfall",
    "mean_interval",
    "parse_gains",
    "path_distance",
    "pid_tf",
    "read_gains",
    "run_costs",
    "tune",
]
