"""Shared test configuration: headless matplotlib, the shipped defaults, hypothesis profiles."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib
from hypothesis import settings

matplotlib.use("Agg")

# Hypothesis profiles. "ci", the default: derandomised (the examples are a function of the
# test alone), so every run of the suite tries the same examples and a failure reproduces;
# no example database (nothing read from or written to .hypothesis/ changes a run); no
# deadline (the first call of a filter or controller builds or loads compiled CasADi code);
# the reproduction blob printed with any failure. "dev", chosen with HYPOTHESIS_PROFILE=dev:
# random examples, four times as many, with the database, to look for new failures. A
# test's own @settings(max_examples=...) still overrides the count in either profile.
settings.register_profile(
    "ci", derandomize=True, deadline=None, max_examples=50, database=None, print_blob=True
)
settings.register_profile("dev", deadline=None, max_examples=200, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
