"""The comparison library, its diagnostics, its figures and the `arbiter compare` command."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolbox.avoidance import FILTERS, VFH
from toolbox.cli import main
from toolbox.compare import (
    Comparison,
    clutter_worlds,
    compare,
    format_table,
    mean_tick_time,
    monte_carlo,
    summarize,
    wilson_interval,
    winners,
)
from toolbox.controllers import CONTROLLERS, make_controller
from toolbox.diagnostics import (
    failure_diagnostics,
)
from toolbox.metrics import METRICS
from toolbox.params import SimParams, VFHParams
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
    # The labelled filter is the object given: its run is that filter's run alone.
    alone = simulate(SINGLE, make_controller("pid"), VFH(VFHParams(gap_rule="nearest_to_target")))
    assert custom.run("pid", "vfh+")["outcome"] == alone.outcome[0]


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
    assert s["counts"] == {"goal": 2, "collision": 1, "stalled": 1, "timeout": 0, "diverged": 0}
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


def _fake(metrics, extras=None, scenarios=("w0", "w1")):
    controllers = tuple(dict.fromkeys(c for c, _ in metrics))
    filters = tuple(dict.fromkeys(f for _, f in metrics))
    return Comparison(scenarios, controllers, filters, metrics, extras=extras or {})


def test_winners_by_hand():
    def runs(outcome, t, share, clear):
        return {
            "outcome": np.array(outcome),
            "time_to_goal_s": np.array(t),
            "filter_share": np.array(share),
            "min_clearance_m": np.array(clear),
        }

    inf = math.inf
    metrics = {  # two worlds: w0 where nothing acts, w1 where only filtered runs arrive
        ("pid", "none"): runs(["goal", "collision"], [5.0, inf], [0.0, 0.0], [1.0, -0.1]),
        ("pid", "dwa"): runs(["goal", "goal"], [5.0, 9.0], [0.0, 0.3], [1.0, 0.2]),
        ("sm", "none"): runs(["goal", "stalled"], [6.0, inf], [0.0, 0.0], [1.1, 0.5]),
        ("sm", "dwa"): runs(["timeout", "goal"], [inf, 8.0], [0.0, 0.4], [0.9, 0.1]),
    }
    w = winners(_fake(metrics))
    assert w["w0"] == {
        "goal_count": 3,
        "combinations": 4,
        "without_filter": ["pid", "sm"],
        "filters_never_acted": True,
        "fastest": "pid/none",  # ties with pid/dwa at 5 s: the registry order wins
        "fastest_time_s": 5.0,
        "fastest_clearance_m": 1.0,
        "with_filter": ["pid/dwa"],
    }
    assert w["w1"] == {
        "goal_count": 2,
        "combinations": 4,
        "without_filter": [],
        "filters_never_acted": False,
        "fastest": "sm/dwa",
        "fastest_time_s": 8.0,
        "fastest_clearance_m": 0.1,
        "with_filter": ["pid/dwa", "sm/dwa"],
    }


def test_mean_tick_time_by_hand():
    fake = _fake({("pid", "none"): {"tick_time_s": np.array([1e-4, 3e-4])}})
    assert mean_tick_time(fake) == {"pid": {"none": pytest.approx(2e-4)}}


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
    # stderr is not a terminal: progress as plain lines, one per combination here, and the
    # last says all are done.
    lines = err.strip().splitlines()
    assert all(line.startswith("compare: ") for line in lines) and "\r" not in err
    assert lines[-1].startswith("compare: 4/4 (100 %)")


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


def test_workers_give_the_same_metrics_as_one_process():
    one = monte_carlo(range(3), ["pid", "p"], ["qp", "dwa"])
    two = monte_carlo(range(3), ["pid", "p"], ["qp", "dwa"], workers=2)
    assert one.controllers == two.controllers and one.filters == two.filters
    for key, metrics in one.metrics.items():
        for name, values in metrics.items():
            if name != "tick_time_s":  # wall time
                np.testing.assert_array_equal(values, two.metrics[key][name])


def test_workers_must_be_a_positive_integer():
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        monte_carlo(range(1), ["pid"], ["none"], workers=0)


@pytest.mark.parametrize(
    ("scenarios", "controllers", "filters", "error", "match"),
    [
        ([], ["pid"], ["none"], ValueError, r"scenarios must be .* non-empty list .* got \[\]"),
        ("clutter", ["pid"], ["none"], TypeError, r"scenarios must be .* got str 'clutter'"),
        ([SINGLE, "slalom"], ["pid"], ["none"], TypeError, r"scenarios\[1\] must be a Scenario"),
        (
            SINGLE,
            ["pid"],
            {"vfh": "vfh"},
            TypeError,
            r"filters\['vfh'\] must be a filter from toolbox.avoidance \(make_filter\(name\)\), "
            r"got str 'vfh'",
        ),
        (
            SINGLE,
            {"mine": "pid"},
            ["none"],
            TypeError,
            r"controllers\['mine'\] must be a controller from toolbox.controllers",
        ),
        (SINGLE, ["pid"], {"x": 3}, TypeError, r"filters\['x'\] must be a filter .* got int 3"),
    ],
)
def test_wrong_objects_are_refused_before_any_run(scenarios, controllers, filters, error, match):
    with pytest.raises(error, match=match):
        compare(scenarios, controllers, filters)


def test_wrong_parameter_classes_are_a_type_error():
    with pytest.raises(TypeError, match="compare: lidar must be a LidarParams or None, got dict"):
        compare(SINGLE, ["pid"], ["none"], lidar={"noise_std": 0.1})


def test_clutter_worlds_reports_progress_and_equals_one_load_per_seed():
    calls = []
    worlds = clutter_worlds(range(3, 1203), progress=calls.append)
    assert sum(calls) == 1200 and len(calls) == 3  # in chunks of one file read each
    for i in (0, 777, 1199):
        alone = load_scenario("clutter", seed=3 + i)
        assert worlds[i].name == alone.name
        np.testing.assert_array_equal(worlds[i].obstacles, alone.obstacles)
