"""Nonlinear gain maps: each cell is the simulator's verdict, and the agreement is counted."""

from __future__ import annotations

import numpy as np
import pytest

from toolbox.controllers import make_controller
from toolbox.params import PParams, PurePursuitParams, SimParams
from toolbox.simulate import simulate
from toolbox.stability import StabilityMap, agreement, nonlinear_map
from toolbox.stability.runs import standard_scenario


def test_every_cell_is_the_run_of_its_gains_from_each_heading():
    m = nonlinear_map("p", "kp_lin", "kp_ang", n=4, headings=(0.0, 180.0), t_max=20.0)
    assert m.reached.shape == (4, 4, 2)
    # Independently: the same gains simulated one by one, outcome "goal" or not.
    for iy in (0, 3):
        for ix in (0, 2, 3):
            for j, heading in enumerate(m.headings):
                gains = PParams(kp_lin=float(m.x[ix]), kp_ang=float(m.y[iy]))
                r = simulate(
                    standard_scenario(3.0, heading, 20.0),
                    make_controller("p", gains),
                    sim=SimParams(record_scans=False),
                )
                assert m.reached[iy, ix, j] == (r.outcome[0] == "goal")
                if r.outcome[0] == "goal":
                    assert m.time_to_goal[iy, ix, j] == pytest.approx(r.end_time[0])
    assert np.array_equal(m.stable, m.reached.all(axis=-1))
    assert m.reached.any() and not m.reached.all()  # the box holds both verdicts


def test_pure_pursuit_keeps_its_steering():
    m = nonlinear_map("pp_curvature", "kp", "lookahead", n=2, headings=(90.0,), t_max=15.0)
    gains = PurePursuitParams(kp=float(m.x[1]), lookahead=float(m.y[0]), steering="curvature")
    r = simulate(
        standard_scenario(3.0, 90.0, 15.0),
        make_controller("pp", gains),
        sim=SimParams(record_scans=False),
    )
    assert m.reached[0, 1, 0] == (r.outcome[0] == "goal")


def test_agreement_counts_cells():
    m = nonlinear_map("p", "kp_lin", "kp_ang", n=2, headings=(0.0,), t_max=10.0)
    linear = StabilityMap(
        "kp_lin", "kp_ang", m.x, m.y, np.zeros((2, 2)), ~m.stable, "flipped", "x", "y", None
    )
    a = agreement(m, linear)
    assert a["agree"] == 0.0 and a["cells"] == 4.0
    assert a["linear_only"] + a["nonlinear_only"] == 1.0
    assert a["stable_nonlinear"] == float(m.stable.mean())
    same = StabilityMap("kp_lin", "kp_ang", m.x, m.y, np.zeros((2, 2)), m.stable, "", "", "", None)
    assert agreement(m, same)["agree"] == 1.0
    other = StabilityMap("kp", "kp_ang", m.x, m.y, np.zeros((2, 2)), m.stable, "", "", "", None)
    with pytest.raises(ValueError, match="share their gains and grid"):
        agreement(m, other)


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        (("lqr", "kp", "ki"), {}, "controller must be one of p, pid"),
        (("p", "kp_lin", "kp"), {}, "PParams has no ranged gain 'kp'"),
        (("p", "kp_lin", "kp_ang"), {"n": 1}, "n must be an integer >= 2, got 1"),
        (("p", "kp_lin", "kp_ang"), {"headings": ()}, "headings must not be empty"),
    ],
)
def test_bad_arguments_are_refused(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        nonlinear_map(*args, **kwargs)
