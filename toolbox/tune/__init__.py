"""Gains by design and by optimisation, checked on worlds the tuning did not see.

* :mod:`toolbox.tune.design`: P, PI or PID gains of one channel for a crossover and a phase
  margin (or the fastest crossover that meets given margins), on the model's own plants.
"""

from __future__ import annotations

from toolbox.tune.design import (
    FORMS,
    ChannelDesign,
    DesignError,
    design_channel,
    design_loop,
    pid_tf,
)

__all__ = [
    "FORMS",
    "ChannelDesign",
    "DesignError",
    "design_channel",
    "design_loop",
    "pid_tf",
]
