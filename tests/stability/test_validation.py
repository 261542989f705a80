"""Tallies of validations, on hand-made predictions and runs."""

from __future__ import annotations

import numpy as np
import pytest

from toolbox.stability import Prediction, RunClasses, Validation, validation_summary


def _validation(predicted, observed, explanation, reached, near):
    n = len(predicted)
    zeros = np.zeros(n)
    pred = Prediction(
        np.array(predicted), np.ones(n, bool), zeros, np.ones(n, bool), np.ones(n, bool), zeros
    )
    # cls, then eight diagnostics, reached, near-goal heading.
    runs = RunClasses(np.array(observed), *[zeros] * 8, np.array(reached), zeros)
    return Validation("x", {"g": zeros}, np.array(near), pred, runs, np.array(explanation))


def test_summary_of_one_validation_by_hand():
    v = _validation(
        ["converged", "converged", "overshooting", "oscillating"],
        ["converged", "oscillating", "oscillating", "oscillating"],
        ["", "saturation", "u_turn", ""],
        [True, True, False, False],
        [False, True, True, False],
    )
    assert v.summary() == {
        "reached_goal_tolerance": 0.5,
        "points": 4,
        "near_boundary": 2,
        "agreement": 0.5,
        "predicted_vs_observed": {
            "converged->converged": 1,
            "converged->oscillating": 1,
            "oscillating->oscillating": 1,
            "overshooting->oscillating": 1,
        },
        "explanations": {"saturation": 1, "u_turn": 1},
    }


def test_validation_summary_totals_over_controllers():
    a = _validation(
        ["converged", "converged", "diverged"],
        ["converged", "overshooting", "diverged"],
        ["", "unexplained", ""],
        [True, True, False],
        [False, False, False],
    )
    b = _validation(
        ["converged", "oscillating"],
        ["converged", "converged"],
        ["", "heading_spiral"],
        [True, True],
        [True, True],
    )
    s = validation_summary({"a": a, "b": b})
    assert list(s["per_controller"]) == ["a", "b"]
    assert s["per_controller"]["b"] == b.summary()
    assert (s["points"], s["disagreements"], s["unexplained"]) == (5, 2, 1)
    assert s["agreement"] == pytest.approx(3 / 5)
    assert (s["predicted_converged"], s["predicted_converged_confirmed"]) == (3, 2)
    with pytest.raises(ValueError, match="empty"):
        validation_summary({})
