"""The comparison library, its diagnostics, its figures and the `arbiter compare` command."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from toolbox.avoidance import FILTERS, VFH
from toolbox.cli import main
from toolbox.compare import (
    braking_distance,
    clutter_worlds,
    compare,
    end_contact,
    failure_diagnostics,
    format_table,
    gap_turn_away_share,
    monte_carlo,
    side_reversals,
    summarize,
    wilson_interval,
)
from toolbox.controllers import CONTROLLERS, make_controller
from toolbox.metrics import METRICS
from toolbox.params import RobotParams, SimParams, VFHParams
from toolbox.plotting import (
    plot_comparison_grid,
    plot_filter_internals,
    plot_outcome_rates,
)
from toolbox.simulate import simulate
from toolbox.world import load_scenario

SINGLE = load_scenario("single_obstacle")


def test_each_combination_is_one_batch_and_equals_single_runs():
    worlds = [SINGLE, load_scenario("slalom"), load_scenario("open_field")]
    c = compare(worlds, ["pid", "sm"], ["none", "dwa"])
    assert c.n == 3 and c.controllers == ("pid", "sm") and c.filters == ("none", "dwa")
    for key, res in c.results.items():
        assert res.n == 3 and set(c.metrics[key]) == set(METRICS)
    for i, w in enumerate(worlds):
        alone = simulate(w, make_controller("pid"), FILTERS["dwa"]())
        assert c.run("pid", "dwa", i)["outcome"] == alone.outcome[0]
        assert c.run("pid", "dwa", w.name)["end_time_s"] == pytest.approx(alone.end_time[0])


def test_default_combinations_come_from_the_registries_and_labels_may_be_given():
    calls = []
    c = compare(SINGLE, progress=calls.append, keep_results=False)
    assert c.controllers == tuple(CONTROLLERS) and c.filters == tuple(FILTERS)
    assert calls == [1] * (len(CONTROLLERS) * len(FILTERS)) and not c.results
    custom = compare(SINGLE, ["pid"], {"vfh+": VFH(VFHParams(gap_rule="nearest_to_target"))})
    assert custom.filters == ("vfh+",)
    assert custom.run("pid", "vfh+")["outcome"] in ("goal", "collision", "stalled", "timeout")


def test_pre_clamp_can_be_turned_off():
    on = compare(SINGLE, ["pid"], ["pf"])
    off = compare(
        SINGLE, ["pid"], ["pf"], sim=SimParams(record_scans=False, clamp_before_filter=False)
    )
    assert on.saturate and not off.saturate
    # The raw output exceeds v_max either way; the filter sees it clamped only when on.
    assert np.abs(on.results[("pid", "pf")].commands_raw[..., 0]).max() > 1.0
    assert np.abs(on.results[("pid", "pf")].commands_filtered[..., 0]).max() <= 1.0
    assert np.abs(off.results[("pid", "pf")].commands_filtered[..., 0]).max() > 1.0


@pytest.mark.parametrize(
    ("controllers", "filters", "match"),
    [
        (["pid", "nope"], None, "controllers must be among"),
        (None, ["dwa", "dwa"], "must not repeat"),
        ([], None, "non-empty"),
        ("pid", None, "non-empty list"),
    ],
)
def test_bad_combinations_are_refused(controllers, filters, match):
    with pytest.raises(ValueError, match=match):
        compare(SINGLE, controllers, filters)


def test_monte_carlo_steps_all_worlds_of_a_combination_together():
    mc = monte_carlo(range(5), ["pid"], ["none", "dwa"], extra=failure_diagnostics)
    assert mc.scenarios == tuple(f"clutter-{s}" for s in range(5))
    s = mc.summary()["pid"]["dwa"]
    assert s["n"] == 5 and sum(s["counts"].values()) == 5
    assert set(mc.extras[("pid", "dwa")]) >= {"collisions", "stalled_side_reversals_median"}
    assert [w.name for w in clutter_worlds([7, 3])] == ["clutter-7", "clutter-3"]


def test_summarize_by_hand():
    m = {
        "outcome": np.array(["goal", "goal", "collision", "stalled"]),
        "path_ratio": np.array([1.0, 1.5, 0.2, 0.4]),
        "min_clearance_m": np.array([0.1, 0.3, -0.01, np.inf]),
    }
    s = summarize(m)
    assert s["counts"] == {"goal": 2, "collision": 1, "stalled": 1, "timeout": 0}
    assert s["rates"]["goal"] == 0.5
    # goal runs only: 1.0 and 1.5; linear quantiles 1.125, 1.25, 1.375
    assert s["medians"]["path_ratio"] == {"median": 1.25, "q25": 1.125, "q75": 1.375, "n": 2}
    # finite values only: -0.01, 0.1, 0.3
    assert s["medians"]["min_clearance_m"]["median"] == pytest.approx(0.1)
    assert s["medians"]["min_clearance_m"]["n"] == 3
    none = summarize({"outcome": np.array(["collision"]), "path_ratio": np.array([0.3])})
    assert none["medians"]["path_ratio"]["median"] is None


def test_wilson_interval_reference_values():
    # Standard tabulated 95 % Wilson intervals.
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    assert wilson_interval(50, 100) == pytest.approx((0.4038, 0.5962), abs=1e-4)
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(3, 2)


def test_braking_distance_is_the_exponential_decay_of_the_actuator():
    # v̇ = -(k_act + β) v from v_max: distance v_max / (k_act + β).
    robot = RobotParams(k_act=4.0, beta_lin=0.5, v_max=0.8)
    assert braking_distance(robot) == pytest.approx(0.8 / 4.5, rel=1e-6)


def test_end_contact_bearing_of_the_obstacle():
    r = simulate(SINGLE, make_controller("pid"))  # straight into the circle ahead
    speed, bearing = end_contact(r)
    assert r.outcome[0] == "collision" and abs(bearing[0]) < 1e-6 and speed[0] > 0.5


def test_gap_turn_away_share_and_side_reversals_on_synthetic_memory():
    r = simulate(load_scenario("open_field"), make_controller("pid"))
    k = int(r.end_tick[0])
    gap, active, side = np.zeros(k), np.zeros(k, dtype=bool), np.zeros(k, dtype=np.int8)
    gap[:4] = [math.pi, 0.1, -2.0, 0.5]
    active[:3] = True  # the fourth gap is on an inactive tick: it does not count
    side[:8] = [0, 1, 1, 0, -1, -1, 1, 0]
    memory = {"gap_angle": gap[:, None], "active": active[:, None], "side": side[:, None]}
    fake = dataclasses.replace(r, filter_memory=memory)
    # Target direction of the first ticks, by hand: the goal (4, 3) from the start (0, 0, 0)
    # is atan2(3, 4) = 36.9° to the left; the robot has barely turned in three ticks.
    beta = math.atan2(3.0, 4.0)
    away = [abs((g - beta + math.pi) % (2 * math.pi) - math.pi) > math.pi / 2 for g in gap[:3]]
    assert away == [True, False, True]
    assert gap_turn_away_share(fake)[0] == pytest.approx(2 / 3)
    assert side_reversals(fake)[0] == 2  # 1 → -1 at tick 4, -1 → 1 at tick 6
    with pytest.raises(ValueError, match="needs a VFH run"):
        gap_turn_away_share(r)


def test_format_table_single_run_and_sweep():
    one = compare(SINGLE, ["pid", "pp"], ["none", "vfh"], keep_results=False)
    lines = format_table(one).splitlines()
    assert len(lines) == 2 + 4 and lines[2].split()[:3] == ["pid", "none", "collision"]
    mc = monte_carlo(range(3), ["pid"], ["none"])
    text = format_table(mc)
    assert "goal %" in text and "(3 worlds per combination)" in text


def test_figures_have_one_panel_per_combination_and_labelled_axes():
    c = compare([SINGLE, load_scenario("u_trap")], ["pid", "sm"], ["pf", "dwa", "vfh"])
    grid = plot_comparison_grid(c, "u_trap")
    panels = [ax for ax in grid.axes if ax.get_title()]
    assert len(panels) == 6 and "x [m]" in grid.axes[-1].get_xlabel()
    rates = plot_outcome_rates(c.summary())
    assert rates.axes[0].get_ylabel() == "share of worlds [%]"
    internals = plot_filter_internals(
        {
            "vfh": (c.results[("pid", "vfh")], 0),
            "pf": (c.results[("pid", "pf")], 0),
            "dwa": (c.results[("pid", "dwa")], 1),
        }
    )
    labels = [ax.get_ylabel() for ax in internals.axes]
    assert "body-frame angle φ [deg]" in labels and "sector minimum range [m]" in labels
    with pytest.raises(ValueError, match="needs a run of that filter"):
        plot_filter_internals({"vfh": (c.results[("pid", "dwa")], 0)})


def test_cli_compare_prints_the_table(capsys):
    argv = ["compare", "--controllers", "pid,pp", "--filters", "vfh,dwa", "--scenario", "u_trap"]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    rows = out.strip().splitlines()[2:]
    assert [r.split()[:2] for r in rows] == [
        ["pid", "vfh"],
        ["pid", "dwa"],
        ["pp", "vfh"],
        ["pp", "dwa"],
    ]
    assert err == ""  # stderr is not a terminal: no progress bar


def test_cli_compare_seeds_runs_a_sweep(capsys):
    assert main(["compare", "--controllers", "pid", "--filters", "dwa", "--seeds", "3"]) == 0
    assert "(3 worlds per combination)" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv",
    [
        ["compare", "--controllers", "pid,xx"],
        ["compare", "--filters", ""],
        ["compare", "--seeds", "0"],
        ["compare", "--noise", "-1"],
        ["compare", "--scenario", "nowhere"],
        ["compare", "--seeds", "two"],
    ],
)
def test_cli_compare_bad_arguments_give_one_line_and_exit_2(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse type errors exit directly
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]
