"""The committed figure-eight report: the MPC tracks closest, and the curve's facts hold."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from toolbox.trajectories import curvature

NUMBERS = Path(__file__).resolve().parents[2] / "reports" / "figure_eight" / "numbers.json"


def test_the_mpc_tracks_the_figure_eight_closer_than_every_other_controller():
    n = json.loads(NUMBERS.read_text())
    rms = {k: v["cross_track_rms_m"] for k, v in n["tracking"].items()}
    assert set(rms) == {"p", "pid", "pp_seed", "pp_curvature", "sm", "mpc"}
    assert all(rms["mpc"] < v for k, v in rms.items() if k != "mpc")
    assert n["tracking"]["mpc"]["outcome"] == "goal"


def test_the_curve_facts_of_the_report_match_the_formula():
    n = json.loads(NUMBERS.read_text())["curve"]
    assert n["kappa_at_crossover_per_m"] == 0.0
    # The peaks: local maxima of (19), checked on a grid independent of the report's.
    t = np.linspace(0.0, 2 * np.pi, 1_000_001)
    k = curvature(t)
    assert abs(n["peak_kappa_per_m"] - k.max()) < 1e-9
    for tp in n["peak_t_rad"]:
        assert abs(curvature(np.array([tp]))[0] - k.max()) < 1e-8
